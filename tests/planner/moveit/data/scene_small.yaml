# A small MoveIt PlanningScene for the tests: a table plate in front of the Panda and a post,
# written the way MoveIt dumps scenes (primitive_poses relative to the object pose).
name: test_scene
robot_model_name: panda
robot_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7, panda_finger_joint1]
    position: [0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0.035]
  multi_dof_joint_state:
    joint_names: [virtual_joint]
    transforms: [{translation: [0, 0, 0], rotation: [0, 0, 0, 1]}]
allowed_collision_matrix:
  entry_names: [panda_hand, panda_link7]
  entry_values:
    - [false, true]
    - [true, false]
world:
  collision_objects:
    - id: table
      header: {frame_id: world}
      pose: {position: [0.6, 0, 0], orientation: [0, 0, 0, 1]}
      primitives:
        - type: box
          dimensions: [0.5, 0.8, 0.04]
      primitive_poses:
        - position: [0, 0, 0.2]
          orientation: [0, 0, 0, 1]
    - id: post
      primitives:
        - type: cylinder
          dimensions: [0.6, 0.03]
        - type: sphere
          dimensions: [0.05]
      primitive_poses:
        - position: {x: 0.45, y: 0.35, z: 0.5}
          orientation: {x: 0, y: 0, z: 0, w: 1}
        - position: [0.45, 0.35, 0.85]
          orientation: [0, 0, 0.7071068, 0.7071068]
