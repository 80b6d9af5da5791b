# core: math & geometry types, errors, logging, URDF/SRDF model loading.
# Depends on no other fiore module and on none of Bullet, FCL, OMPL, OpenCV, OSMesa.
add_library(fiore_core
  error.cpp
  geometry.cpp
  log.cpp
  mesh.cpp
  model.cpp
  srdf.cpp
  text_util.cpp
  xml_util.cpp
)
add_library(fiore::core ALIAS fiore_core)
target_link_libraries(fiore_core
  PUBLIC fiore::options Eigen3::Eigen
  PRIVATE urdfdom::urdfdom_model tinyxml2::tinyxml2 spdlog::spdlog)
