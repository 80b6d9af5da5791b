# hardware: live-robot backends of core's robot interface.
#   ros/           RosRobot: core/robot_interface.hpp over ROS 1 (roscpp + actionlib)
#   ros/msgs/      control_msgs .msg/.action definitions, C++ generated at build time with
#                  Debian's genmsg/gencpp (Debian ships no control_msgs)
#   ros_emulator/  serves the same topics/actions from the twin (`fiore twin ros-emulate`)
# Everything here builds only when the ROS 1 packages of scripts/setup.sh are installed;
# FIORE_HAVE_ROS tells the rest of the tree (apps, tests, bench) whether it did.
option(FIORE_WITH_ROS "Build the ROS 1 backend and emulator when the ROS packages are present" ON)
set(FIORE_HAVE_ROS OFF CACHE INTERNAL "ROS 1 backend built")
if(NOT FIORE_WITH_ROS)
  return()
endif()

find_package(PkgConfig REQUIRED)
pkg_check_modules(ROS1 QUIET IMPORTED_TARGET roscpp actionlib)
# genmsg/gencpp are Debian's python3 modules: use the system interpreter, never a pyenv shim.
find_program(FIORE_ROS_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
set(_gencpp /usr/lib/gencpp/gen_cpp.py)
set(_genaction /usr/lib/actionlib_msgs/genaction.py)
set(_msgdirs std_msgs trajectory_msgs actionlib_msgs geometry_msgs)
set(_missing "")
if(NOT ROS1_FOUND)
  list(APPEND _missing "roscpp/actionlib (pkg-config)")
endif()
foreach(f ${_gencpp} ${_genaction})
  if(NOT EXISTS ${f})
    list(APPEND _missing ${f})
  endif()
endforeach()
foreach(d ${_msgdirs})
  if(NOT EXISTS /usr/share/${d}/msg)
    list(APPEND _missing /usr/share/${d}/msg)
  endif()
endforeach()
if(FIORE_ROS_PYTHON)
  execute_process(COMMAND ${FIORE_ROS_PYTHON} -c "import genmsg, gencpp, em"
    RESULT_VARIABLE _pyok OUTPUT_QUIET ERROR_QUIET)
  if(NOT _pyok EQUAL 0)
    list(APPEND _missing "python3 genmsg/gencpp/em")
  endif()
else()
  list(APPEND _missing /usr/bin/python3)
endif()
if(_missing)
  message(STATUS "fiore: ROS 1 backend not built (missing: ${_missing}); scripts/setup.sh installs it")
  return()
endif()
set(FIORE_HAVE_ROS ON CACHE INTERNAL "ROS 1 backend built")
message(STATUS "fiore: ROS 1 backend and emulator enabled")

# ------------------------------------------------------------- control_msgs generation
set(_src ${CMAKE_CURRENT_SOURCE_DIR}/ros/msgs/control_msgs)
set(_gen ${CMAKE_CURRENT_BINARY_DIR}/ros_msgs)
set(_msgs JointTolerance GripperCommand)
set(_actions FollowJointTrajectory GripperCommand)
set(_incargs -I control_msgs:${_src}/msg -I control_msgs:${_gen}/msg)
foreach(d ${_msgdirs})
  list(APPEND _incargs -I ${d}:/usr/share/${d}/msg)
endforeach()
set(_headers "")
set(_actionmsgs "")
foreach(a ${_actions})
  set(_outs "")
  foreach(s Action ActionGoal ActionResult ActionFeedback Goal Result Feedback)
    list(APPEND _outs ${_gen}/msg/${a}${s}.msg)
  endforeach()
  add_custom_command(OUTPUT ${_outs}
    COMMAND ${FIORE_ROS_PYTHON} ${_genaction} -o ${_gen}/msg ${_src}/action/${a}.action
    DEPENDS ${_src}/action/${a}.action ${_genaction}
    COMMENT "genaction control_msgs/${a}" VERBATIM)
  list(APPEND _actionmsgs ${_outs})
endforeach()
file(GLOB _ownmsgs ${_src}/msg/*.msg)
foreach(m ${_ownmsgs} ${_actionmsgs})
  get_filename_component(_name ${m} NAME_WE)
  set(_h ${_gen}/include/control_msgs/${_name}.h)
  add_custom_command(OUTPUT ${_h}
    COMMAND ${FIORE_ROS_PYTHON} ${_gencpp} -p control_msgs -o ${_gen}/include/control_msgs
            -e /usr/share/gencpp ${_incargs} ${m}
    DEPENDS ${m} ${_ownmsgs} ${_actionmsgs} ${_gencpp}
    COMMENT "gencpp control_msgs/${_name}" VERBATIM)
  list(APPEND _headers ${_h})
endforeach()
add_custom_target(fiore_hardware_ros_msgs_gen DEPENDS ${_headers})
add_library(fiore_hardware_ros_msgs INTERFACE)
add_library(fiore::hardware_ros_msgs ALIAS fiore_hardware_ros_msgs)
add_dependencies(fiore_hardware_ros_msgs fiore_hardware_ros_msgs_gen)
target_include_directories(fiore_hardware_ros_msgs SYSTEM INTERFACE ${_gen}/include)
target_link_libraries(fiore_hardware_ros_msgs INTERFACE PkgConfig::ROS1)

# ------------------------------------------------------------- backend
add_library(fiore_hardware_ros
  ros/ros_config.cpp
  ros/msg_convert.cpp
  ros/ros_robot.cpp
)
add_library(fiore::hardware_ros ALIAS fiore_hardware_ros)
target_link_libraries(fiore_hardware_ros
  PUBLIC fiore::core fiore::robots
  PRIVATE fiore::options nlohmann_json::nlohmann_json
  PUBLIC fiore::hardware_ros_msgs)
target_compile_definitions(fiore_hardware_ros PUBLIC FIORE_HAVE_ROS=1
  PRIVATE FIORE_HARDWARE_CONFIG_DIR="${CMAKE_CURRENT_SOURCE_DIR}/ros/config")

# ------------------------------------------------------------- emulator
add_library(fiore_hardware_ros_emulator
  ros_emulator/emulator.cpp
  ros_emulator/launch.cpp
)
add_library(fiore::hardware_ros_emulator ALIAS fiore_hardware_ros_emulator)
target_link_libraries(fiore_hardware_ros_emulator
  PUBLIC fiore::core fiore::robots fiore::worlds fiore::twin fiore::hardware_ros
  PRIVATE fiore::options fiore::hardware_ros_msgs nlohmann_json::nlohmann_json)

# ROS 1 generated messages use std::allocator<void>::rebind, removed in C++20: every target
# that includes a ROS header compiles as C++17 (the project headers it includes are C++17).
set_target_properties(fiore_hardware_ros fiore_hardware_ros_emulator PROPERTIES CXX_STANDARD 17)
