# A MoveIt MotionPlanRequest for scene_small.yaml: from "ready" to a pose over the table.
group_name: panda_arm
planner_id: RRTConnect
allowed_planning_time: 2.0
num_planning_attempts: 1
max_velocity_scaling_factor: 0.5
max_acceleration_scaling_factor: 0
start_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    position: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
goal_constraints:
  - joint_constraints:
      - {joint_name: panda_joint1, position: 1.2}
      - {joint_name: panda_joint2, position: 0.3}
      - {joint_name: panda_joint3, position: 0.0}
      - {joint_name: panda_joint4, position: -1.8}
      - {joint_name: panda_joint5, position: 0.0}
      - {joint_name: panda_joint6, position: 2.0}
      - {joint_name: panda_joint7, position: 0.785, tolerance_above: 0.01, tolerance_below: 0.01, weight: 1.0}
