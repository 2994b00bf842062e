"""Execution: the central node (Alg. 2), executors (a simulated cell first), recovery, journal."""
