# twin: Bullet digital twin of fiore_mm in a generated greenhouse, with headless RGB-D rendering.
# Bullet in MODULE mode (absolute include dirs; float build); OSMesa through pkg-config. Never
# link libGL / OpenGL::GL here: libOSMesa exports the gl* symbols itself (docs: TOOLCHAIN).
find_package(Bullet REQUIRED MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)

add_library(fiore_twin
  twin.cpp
  sensors.cpp
  camera.cpp
  twin_robot.cpp
  render/tessellate.cpp
  render/osmesa_renderer.cpp
)
add_library(fiore::twin ALIAS fiore_twin)
target_include_directories(fiore_twin SYSTEM PRIVATE ${BULLET_INCLUDE_DIRS})
target_link_libraries(fiore_twin
  PUBLIC fiore::core fiore::robots fiore::worlds
  PRIVATE fiore::options ${BULLET_LIBRARIES} PkgConfig::OSMESA)
