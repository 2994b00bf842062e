# Five plies on one mould. Plies 1 and 2 lie side by side; ply 3 covers both; ply 4 covers ply 2
# only; ply 5 covers plies 3 and 4. A ply is inspected before another covers it, so plies 1 and 2
# (and 3 and 4) are independent and the planner has real alternatives.
name: draping-5-plies
objects:
  ply: [ply1, ply2, ply3, ply4, ply5]
init:
  - foreach: {?p: ply}
    atoms: ["ply-at(?p, table)", "carrier-at(?p, home)"]
goal:
  - foreach: {?p: ply}
    atoms: ["draped(?p)", "inspected(?p)", "annotated(?p)"]
tasks:
  - foreach: {?p: ply}
    tasks: ["transport(?p)", "draping(?p)", "inspection(?p)", "annotation(?p)"]
overrides:
  # The largest ply is too floppy for the gripper alone: collaborative or manual transport only.
  - {task: transport(ply5), agents: [operator+ur10, operator+kuka, operator]}
precedence:
  - {before: [inspection(ply1), inspection(ply2)], after: [transport(ply3)]}
  - [inspection(ply2), transport(ply4)]
  - {before: [inspection(ply3), inspection(ply4)], after: [transport(ply5)]}
transitions:
  # Sequence-dependent effort (estimate): the operator walks from the mould back to the table
  # before carrying a ply.
  operator:
    - foreach: {?p: ply, ?q: ply}
      transitions:
        - {from: "draping(?p)", to: "transport(?q)", effort: 0.3}
        - {from: "inspection(?p)", to: "transport(?q)", effort: 0.3}
        - {from: "annotation(?p)", to: "transport(?q)", effort: 0.3}
