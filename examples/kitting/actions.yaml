# Kitting cell. Units: duration in seconds; effort in effort points (human: Borg CR-10 x minutes;
# robot: same scale). All figures are ESTIMATES for a small desktop assembly.
primitives:
  pick-place:
    agents: [robot, human]
    duration: {robot: 6.0, human: 4.0}
    effort: {robot: 0.3, human: 0.2}
    executor: {name: motion}
  mount-plate:
    agents: [human, both]
    duration: {human: 12.0, both: 8.0}
    effort: {human: 0.8, both: 0.4}
    executor: {name: operator}
  fasten:
    agents: [robot, human]
    # estimate: a screwdriving robot 5 s per screw; by hand 9 s.
    duration: {robot: 5.0, human: 9.0}
    effort: {robot: 0.2, human: 0.5}
    executor: {name: screwdriver, params: {torque_nm: 1.2}}
    recovery:
      - name: re-seat-screw
        steps: ["pick-place(?s, bin-screws, ?t)"]
  fit-cover:
    agents: [human]
    duration: {human: 10.0}
    effort: {human: 0.6}
    executor: {name: operator}
  quality-check:
    agents: [human, robot]
    duration: {human: 6.0, robot: 8.0}
    effort: {human: 0.2, robot: 0.1}
    executor: {name: inspection}
composites:
  kit-and-mount:
    parameters: {?p: plate}
    steps: ["pick-place(?p, bin-plates, tray1)", "mount-plate(?p, tray1)"]
  screw-in:
    parameters: {?s: screw, ?p: plate}
    steps: ["pick-place(?s, bin-screws, tray1)", "fasten(?s, ?p, tray1)"]
