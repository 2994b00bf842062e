# The scripted scenario of `make run`: the paper's situations on the simulated draping cell.
commands:
  # The operator ends draping of the first ply early with DrapeNext (Fig. 8e).
  - {gesture: DrapeNext, when: "start:draping(ply1)", delay: 60}
  # While the robot starts moving towards a new ply, the operator raises the arm: the robot
  # stops and an inspection is planned first (Fig. 8f).
  - {gesture: Inspection, when: "start:transport(ply3)", delay: 3}
  # After an inspection the operator asks for a picture of the defect (Fig. 6).
  - {gesture: TakePicture, when: "done:inspection(ply4)", delay: 1}
faults:
  # Ply 2 is not found from the first camera pose once: the rescan from the second pose works.
  - {primitive: "piece-detection(ply2, cam-top)", times: 1}
  # The grasp of ply 4 fails every time: the recovery (release, detect again, retry) fails too,
  # and the planner gives the transport to the operator.
  - {primitive: "gripper-activation(ply4)", times: 2}
