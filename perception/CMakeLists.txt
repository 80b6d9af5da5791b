# perception: OpenCV pipeline on RGB-D frames (flower identification, ripeness, separation,
# 3D localization). Takes images, depth and intrinsics only: never includes twin/ or planner/.
add_library(fiore_perception
  color.cpp
  depth_split.cpp
  fruit.cpp
  localization.cpp
  peduncle.cpp
  pipeline.cpp
  refine.cpp
  segmentation.cpp
  types.cpp
)
add_library(fiore::perception ALIAS fiore_perception)
target_link_libraries(fiore_perception
  PUBLIC fiore::core fiore::robots fiore::opencv)
