# robots: robot description files (URDF, SRDF, limits, camera) and the kinematics library.
add_library(fiore_robots
  kinematics/arm_kinematics.cpp
  kinematics/euler_zyz.cpp
  kinematics/mecanum.cpp
  robot_description.cpp
)
add_library(fiore::robots ALIAS fiore_robots)
target_link_libraries(fiore_robots PUBLIC fiore::core PRIVATE fiore::options
  nlohmann_json::nlohmann_json)
