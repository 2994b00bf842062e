"""Planning: the plan DAG, cost model, solvers, replanning and plan validation."""
