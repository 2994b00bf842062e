# Draping cell with one operator and two robots: the draping cell of examples/draping, its
# robot doubled. `ur10` is a collaborative arm at the table (a UR10e, as in examples/draping);
# `kuka` a second collaborative arm on the far side of the mould (KUKA LBR iiwa 14 class), a
# little slower between table and mould. Either robot may carry a ply alone, or the operator
# with either one (collaborative transport).
#
# Units and estimates as in examples/draping/actions.yaml (Table I of the reference paper):
# duration in seconds; effort in effort points (the operator's Borg CR-10 x minutes; a robot's
# load on the same number scale). The kuka figures are ESTIMATES (longer reach, ~10 % slower);
# replace them with measured values for a real cell.
units:
  duration: s
  effort: "effort points (human: Borg CR-10 x minutes; robot: same scale)"

# The crew, in lane order: name -> human or robot. Eq. 1 adds a human's effort, subtracts a
# robot's, and counts a team with the operator in it as joint effort.
agents:
  operator: human
  ur10: robot
  kuka: robot

primitives:
  move:
    agents: [ur10, kuka, operator, operator+ur10, operator+kuka]
    duration: {ur10: 7.0, kuka: 8.0, operator: 4.0, operator+ur10: 8.0, operator+kuka: 9.0}
    effort: {ur10: 0.6, kuka: 0.6, operator: 0.25, operator+ur10: 0.3, operator+kuka: 0.3}
    executor: {name: motion, params: {planner: collision-free}}
  carry:
    agents: [ur10, kuka, operator, operator+ur10, operator+kuka]
    duration: {ur10: 7.0, kuka: 8.0, operator: 5.0, operator+ur10: 8.0, operator+kuka: 9.0}
    effort: {ur10: 0.8, kuka: 0.8, operator: 0.6, operator+ur10: 0.35, operator+kuka: 0.35}
    executor: {name: motion, params: {planner: collision-free, payload: ply}}
  piece-detection:
    agents: [ur10, kuka, operator, operator+ur10, operator+kuka]
    duration: {ur10: 2.0, kuka: 2.0, operator: 3.0, operator+ur10: 2.0, operator+kuka: 2.0}
    effort: 0.1
    executor: {name: vision, params: {model: ply-detector}}
    recovery:
      - name: rescan-from-second-pose
        steps: ["piece-detection(?p, cam-side)"]
      - name: next-ply
        postpone: true
  gripper-activation:
    agents: [ur10, kuka, operator, operator+ur10, operator+kuka]
    duration: {ur10: 1.5, kuka: 1.5, operator: 3.0, operator+ur10: 3.0, operator+kuka: 3.0}
    effort: {ur10: 0.1, kuka: 0.1, operator: 0.3, operator+ur10: 0.2, operator+kuka: 0.2}
    executor: {name: gripper, params: {action: grasp}}
    recovery:
      - name: release-detect-retry
        steps: ["gripper-reset(?p)", "piece-detection(?p, cam-top)"]
  gripper-deactivation:
    agents: [ur10, kuka, operator, operator+ur10, operator+kuka]
    duration: {ur10: 1.0, kuka: 1.0, operator: 3.0, operator+ur10: 2.0, operator+kuka: 2.0}
    effort: {ur10: 0.1, kuka: 0.1, operator: 0.3, operator+ur10: 0.2, operator+kuka: 0.2}
    executor: {name: gripper, params: {action: release}}
  gripper-reset:
    agents: [ur10, kuka, operator, operator+ur10, operator+kuka]
    duration: 1.0
    effort: 0.05
    executor: {name: gripper, params: {action: reset}}
  draping:
    agents: [operator]
    duration: {operator: 90.0}
    effort: {operator: 7.5}
    spread: 0.25
    executor: {name: operator, params: {instruction: "Drape the ply onto the mould"}}
  visual-check:
    agents: [operator, ur10, kuka]
    duration: {operator: 25.0, ur10: 40.0, kuka: 40.0}
    effort: {operator: 0.8, ur10: 0.8, kuka: 0.8}
    executor: {name: inspection}
  capture-image:
    agents: [operator, ur10, kuka]
    duration: {operator: 8.0, ur10: 6.0, kuka: 6.0}
    effort: 0.2
    executor: {name: camera}
  record-note:
    agents: [operator]
    duration: {operator: 15.0}
    effort: {operator: 0.3}
    executor: {name: operator, params: {instruction: "Annotate the ply"}}

composites:
  transport:
    parameters: {?p: ply}
    steps:
      - move(?p, home, table)
      - piece-detection(?p, cam-top)
      - gripper-activation(?p)
      - carry(?p, table, mould)
      - gripper-deactivation(?p)
    recovery:
      - name: regrasp
        after: gripper-activation
        steps: ["gripper-reset(?p)", "piece-detection(?p, cam-top)", "gripper-activation(?p)"]
  inspection:
    parameters: {?p: ply}
    steps: ["visual-check(?p)"]
  take-picture:
    parameters: {?p: ply}
    steps: ["capture-image(?p)"]
  annotation:
    parameters: {?p: ply}
    steps: ["record-note(?p)"]
  piece-detection-scan:
    parameters: {?p: ply}
    steps: ["piece-detection(?p, cam-top)"]
