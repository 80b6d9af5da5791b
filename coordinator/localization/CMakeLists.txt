#coordinator / localization : EKF on SE(2) fusing wheel odometry with laser scans matched against
#the known floor map(thesis section 3.2).Depends on core and worlds only.
add_library(fiore_coordinator_localization localizer.cpp motion_model.cpp scan_matcher.cpp)
    add_library(fiore::coordinator_localization ALIAS fiore_coordinator_localization)
        target_link_libraries(
            fiore_coordinator_localization PUBLIC fiore::core fiore::worlds PRIVATE fiore::options)
