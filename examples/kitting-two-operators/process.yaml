# A base plate, six screws and a cover. The plate is kitted and mounted first; the screws go in
# in any order, two operators and the robot working side by side; the plate is checked before
# the cover goes on.
name: kitting-2-operators
objects:
  plate: [base]
  screw: [s1, s2, s3, s4, s5, s6]
  cover: [lid]
init:
  - in-bin(base, bin-plates)
  - in-bin(lid, bin-covers)
  - foreach: {?s: screw}
    atoms: ["in-bin(?s, bin-screws)"]
goal:
  - mounted(lid)
  - checked(base)
  - foreach: {?s: screw}
    atoms: ["fastened(?s, base)"]
tasks:
  - kit-and-mount(base)
  - foreach: {?s: screw}
    tasks: ["screw-in(?s, base)"]
  - quality-check(base)
  - pick-place(lid, bin-covers, tray1)
  - fit-cover(lid, base, tray1)
precedence:
  - before: ["screw-in(s1, base)", "screw-in(s2, base)", "screw-in(s3, base)",
             "screw-in(s4, base)", "screw-in(s5, base)", "screw-in(s6, base)"]
    after: ["quality-check(base)"]
  - ["quality-check(base)", "fit-cover(lid, base, tray1)"]
transitions:
  # The robot changes from the gripper to the screwdriver before its first screw (estimate).
  ur5:
    - foreach: {?s: screw}
      transitions:
        - {from: start, to: "screw-in(?s, base)", effort: 0.1}
