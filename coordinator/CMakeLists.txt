# coordinator: the picking mission of thesis chapter 2, against core's robot interface only
# (never twin/ or server/). One library per room:
#   localization/  EKF: wheel odometry + laser scans matched against the floor map (map -> odom)
#   journal/       SQLite mission journal (WAL, resume) and the end-of-mission report
#   harvest/       arm + camera skills: survey a plant, harvest its flowers into the box
#   mission/       the state machine: dock, stops, driving, battery, faults, retries
add_subdirectory(localization)
add_subdirectory(journal)
add_subdirectory(harvest)
add_subdirectory(mission)
