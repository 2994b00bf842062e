# Draping cell: agents, durations and efforts per primitive (reference paper, Table I).
#
# Units: duration in seconds. Effort in effort points, one scale for human and robot: for the
# operator, Borg CR-10 exertion (0-10) times minutes of work; for the robot, the same number scale
# read as its load (energy and wear). All figures are ESTIMATES for a cell with a 6-axis
# collaborative arm (UR10e class, ~0.25 m/s collaborative speed, table-mould distance ~1.5 m) and
# plies of ~1 m x 0.6 m; replace them with measured values for a real cell.
units:
  duration: s
  effort: "effort points (human: Borg CR-10 x minutes; robot: same scale)"

primitives:
  move:
    agents: [robot, human, both]
    # estimate: 1.5 m at 0.25 m/s collaborative speed plus approach; walking 1.5 m with care.
    duration: {robot: 7.0, human: 4.0, both: 8.0}
    effort: {robot: -5, human: 0.25, both: 0.3}
    executor: {name: motion, params: {planner: collision-free}}
  carry:
    agents: [robot, human, both]
    # estimate: as move, slower with a large floppy ply; carrying is the operator's main load.
    duration: {robot: 7.0, human: 5.0, both: 8.0}
    effort: {robot: 0.8, human: 0.6, both: 0.35}
    executor: {name: motion, params: {planner: collision-free, payload: ply}}
  piece-detection:
    agents: [robot, human, both]
    # estimate: camera to the scan pose + image capture + ply pose estimation ~2 s; an operator
    # finds the ply by eye ~3 s.
    duration: {robot: 2.0, human: 3.0, both: 2.0}
    effort: {robot: 0.1, human: 0.1, both: 0.1}
    executor: {name: vision, params: {model: ply-detector}}
    recovery:
      - name: rescan-from-second-pose      # paper, section III-A: scan again from another pose
        steps: ["piece-detection(?p, cam-side)"]
      - name: next-ply                     # then pick the next ply that precedence allows
        postpone: true
  gripper-activation:
    agents: [robot, human, both]
    # estimate: vacuum gripper ~1.5 s; picking a tacky prepreg ply by hand ~3 s.
    duration: {robot: 1.5, human: 3.0, both: 3.0}
    effort: {robot: 0.1, human: 0.3, both: 0.2}
    executor: {name: gripper, params: {action: grasp}}
    recovery:
      - name: release-detect-retry         # paper, section III-A: deactivate, detect again, retry
        steps: ["gripper-reset(?p)", "piece-detection(?p, cam-top)"]
  gripper-deactivation:
    agents: [robot, human, both]
    duration: {robot: 1.0, human: 3.0, both: 2.0}   # estimate
    effort: {robot: 0.1, human: 0.3, both: 0.2}
    executor: {name: gripper, params: {action: release}}
  gripper-reset:
    agents: [robot, human, both]
    duration: {robot: 1.0, human: 1.0, both: 1.0}   # estimate
    effort: {robot: 0.05, human: 0.05, both: 0.05}
    executor: {name: gripper, params: {action: reset}}
  draping:
    agents: [human]
    # estimate: manual draping of a ~0.6 m^2 ply over a curved mould, 90 s at CR-10 level 5.
    duration: {human: 90.0}
    effort: {human: 7.5}
    spread: 0.25                    # estimate: manual draping time varies a lot between plies
    executor: {name: operator, params: {instruction: "Drape the ply onto the mould"}}
  visual-check:
    agents: [human, robot]
    # estimate: operator inspects fibre orientation and wrinkles ~25 s; the robot sweeps its
    # camera over the ply ~40 s.
    duration: {human: 25.0, robot: 40.0}
    effort: {human: 0.8, robot: 0.8}
    executor: {name: inspection}
  capture-image:
    agents: [human, robot]
    duration: {human: 8.0, robot: 6.0}              # estimate
    effort: {human: 0.2, robot: 0.2}
    executor: {name: camera}
  record-note:
    agents: [human]
    duration: {human: 15.0}                         # estimate: a short note on a tablet
    effort: {human: 0.3}
    executor: {name: operator, params: {instruction: "Annotate the ply"}}

composites:
  transport:                                        # paper, Fig. 4
    parameters: {?p: ply}
    steps:
      - move(?p, home, table)
      - piece-detection(?p, cam-top)
      - gripper-activation(?p)
      - carry(?p, table, mould)
      - gripper-deactivation(?p)
    recovery:
      - name: regrasp                               # the ply slipped back onto the table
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
  piece-detection-scan:                             # requested by the Detection gesture
    parameters: {?p: ply}
    steps: ["piece-detection(?p, cam-top)"]
