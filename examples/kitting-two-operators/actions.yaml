# Kitting and assembly with two operators and one robot at one fixture: the kitting cell of
# examples/kitting with a second operator. `op-left` and `op-right` stand at either side of the
# fixture; `ur5` picks parts and drives screws. Two operators together mount the base plate or
# fit the cover faster than one; an operator with the robot holding the plate faster still.
#
# Duration in seconds; effort in effort points (an operator's Borg CR-10 x minutes; the robot's
# load on the same scale). All figures are ESTIMATES for a bench-top cell; replace them with
# measured values for a real cell.
units:
  duration: s
  effort: "effort points (human: Borg CR-10 x minutes; robot: same scale)"

# The crew, in lane order.
agents:
  op-left: human
  op-right: human
  ur5: robot

primitives:
  pick-place:
    agents: [ur5, op-left, op-right]
    duration: {ur5: 6.0, op-left: 4.0, op-right: 4.0}
    effort: {ur5: 0.3, op-left: 0.2, op-right: 0.2}
    executor: {name: motion}
  mount-plate:
    agents: [op-left, op-right, op-left+op-right, op-left+ur5, op-right+ur5]
    duration: {op-left: 12.0, op-right: 12.0, op-left+op-right: 7.0, op-left+ur5: 8.0, op-right+ur5: 8.0}
    effort: {op-left: 0.8, op-right: 0.8, op-left+op-right: 0.5, op-left+ur5: 0.4, op-right+ur5: 0.4}
    executor: {name: operator}
  fasten:
    agents: [ur5, op-left, op-right]
    duration: {ur5: 5.0, op-left: 9.0, op-right: 9.0}
    effort: {ur5: 0.2, op-left: 0.5, op-right: 0.5}
    executor: {name: screwdriver, params: {torque_nm: 1.2}}
    recovery:
      - name: re-seat-screw
        steps: ["pick-place(?s, bin-screws, ?t)"]
  fit-cover:
    agents: [op-left, op-right, op-left+op-right]
    duration: {op-left: 10.0, op-right: 10.0, op-left+op-right: 6.0}
    effort: {op-left: 0.6, op-right: 0.6, op-left+op-right: 0.5}
    executor: {name: operator}
  quality-check:
    agents: [op-left, op-right, ur5]
    duration: {op-left: 6.0, op-right: 6.0, ur5: 8.0}
    effort: {op-left: 0.2, op-right: 0.2, ur5: 0.1}
    executor: {name: inspection}

composites:
  kit-and-mount:
    parameters: {?p: plate}
    steps: ["pick-place(?p, bin-plates, tray1)", "mount-plate(?p, tray1)"]
  screw-in:
    parameters: {?s: screw, ?p: plate}
    steps: ["pick-place(?s, bin-screws, tray1)", "fasten(?s, ?p, tray1)"]
