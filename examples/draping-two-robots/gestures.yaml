# Gesture label (recogniser class) -> operator command (reference paper, Table II).
gestures:
  Detection:
    meaning: "Trigger the object detection (clap with stretched arms above head)"
    command: request
    action: piece-detection-scan
    bind: next
  Inspection:
    meaning: "Stop current robot operation (raise one hand with a stretched arm)"
    command: request
    action: inspection
    bind: current
    mode: operator
    stop_robot: true
  Transport:
    meaning: "Collaborative transport (move while holding one side of the ply)"
    command: request
    action: transport
    bind: next
    mode: operator+ur10
  Draping:
    meaning: "Manual draping"
    command: request
    action: draping
    bind: current
  DrapeNext:
    meaning: "Require next ply (move the right arm bent 90 degrees)"
    command: done
  TakePicture:
    meaning: "Take a photo of the ply status (point at the location to frame)"
    command: request
    action: take-picture
    bind: last
  unknown:
    command: ignore
  # Not gestures of the shipped model: commands for the dashboard's buttons, a script or ROS 2
  # (`hatp node ros2` serves one Trigger per gesture): stop or resume the kuka alone.
  StopKuka:
    meaning: "Stop the kuka only (the operator and the ur10 go on)"
    command: stop
    mode: kuka
  ResumeKuka:
    meaning: "Let the kuka go on"
    command: resume
    mode: kuka
