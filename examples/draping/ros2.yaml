# ROS 2 bindings of the draping cell for the fake robot (`hatp node fake-robot examples/draping`):
# `hatp run examples/draping --ros2 examples/draping/ros2.yaml`. Keys are executor binding names of
# actions.yaml (or primitive names); primitives in modes no binding runs (the operator's) go to the
# simulated cell. Format: src/hatp/model/bindings.py.
#
# Interface types: no installed ROS 2 Jazzy package has an action whose goal carries a string, so
# the fake robot's actions use test_msgs/action/NestedMessage (numbers and a bool): the goal names
# the primitive by its number in the cell ({primitive_id}) and its nominal duration, the result
# says success (bool) and a reason code, the feedback the fraction done. The gripper is a service
# with test_msgs/srv/BasicTypes, which carries strings. A real robot binds its own types (say
# control_msgs/action/FollowJointTrajectory, a vendor's gripper service) the same way.
connect_timeout: 5

# Every message on this topic is a heartbeat of the robot: 0.5 s of silence stops the robot lane
# (the fake robot publishes at 20 Hz; a real robot's /joint_states does as well).
liveness: {topic: /fake_robot/alive, type: std_msgs/msg/Header, deadline: 0.5, role: robot}

bindings:
  motion:                                   # move, carry
    action: test_msgs/action/NestedMessage
    name: /fake_robot/motion
    goal: &goal {nested_field: {int32_value: "{primitive_id}", float64_value: "{nominal}"}}
    success: &success nested_field.bool_value
    message: &codes
      field: nested_field.int32_value
      codes: {1: ply not found, 2: grasp failed, 3: scripted fault}
    feedback: &progress nested_field.float64_value
    timeout: 60
  vision:                                   # piece-detection
    action: test_msgs/action/NestedMessage
    name: /fake_robot/vision
    goal: *goal
    success: *success
    message: *codes
    feedback: *progress
    timeout: 30
  inspection:                               # visual-check by the robot
    action: test_msgs/action/NestedMessage
    name: /fake_robot/inspection
    goal: *goal
    success: *success
    message: *codes
    feedback: *progress
    timeout: 200
  camera:                                   # capture-image by the robot
    action: test_msgs/action/NestedMessage
    name: /fake_robot/camera
    goal: *goal
    success: *success
    message: *codes
    feedback: *progress
    timeout: 60
  gripper:                                  # gripper-activation, -deactivation, -reset
    service: test_msgs/srv/BasicTypes
    name: /fake_robot/gripper
    request: {string_value: "{primitive}", float64_value: "{nominal}"}
    success: bool_value
    message: string_value
    timeout: 30

sensors:
  - topic: /fake_robot/ply_detected
    type: std_msgs/msg/String
    name: "ply detected: {data}"
    add: ["detected({data})"]
  - topic: /fake_robot/ply_not_found
    type: std_msgs/msg/String
    name: "ply not found: {data}"
  - topic: /fake_robot/grasp_lost
    type: std_msgs/msg/String
    name: "grasp lost: {data}"
    delete: ["gripped({data})"]
