add_subdirectory(localization)
add_subdirectory(journal)
add_subdirectory(harvest)
add_subdirectory(mission)
