add_subdirectory(collision)
add_subdirectory(arm)
add_subdirectory(base)
add_subdirectory(moveit)
