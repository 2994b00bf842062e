# The scripted run of examples/kitting-two-operators: faults only (the cell has no gestures).
faults:
  # The robot loses screw s2 once while driving it: the re-seat recovery picks it again.
  - {primitive: "fasten(s2, base, tray1)", times: 1}
