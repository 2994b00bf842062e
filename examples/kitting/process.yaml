# One base plate, four screws, one cover.
name: kitting-1
objects:
  plate: [base]
  screw: [s1, s2, s3, s4]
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
  - {before: ["screw-in(s1, base)", "screw-in(s2, base)", "screw-in(s3, base)", "screw-in(s4, base)"], after: ["quality-check(base)"]}
  - ["quality-check(base)", "fit-cover(lid, base, tray1)"]
