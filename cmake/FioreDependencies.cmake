# Third-party packages, all from Debian 12 (scripts/setup.sh installs them).
# Third-party headers are SYSTEM includes so -Wall -Wextra stay about our own code.
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(urdfdom REQUIRED)
find_package(tinyxml2 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)

# OpenCV: the full libopencv-dev ships a CMake config; the lighter per-module packages
# (libopencv-core-dev, -imgproc-dev, -imgcodecs-dev) do not, so fall back to plain lookups.
find_package(OpenCV QUIET COMPONENTS core imgproc imgcodecs)
if(OpenCV_FOUND AND NOT FIORE_OPENCV_FALLBACK)
  add_library(fiore_opencv INTERFACE)
  target_link_libraries(fiore_opencv INTERFACE ${OpenCV_LIBS})
  target_include_directories(fiore_opencv SYSTEM INTERFACE ${OpenCV_INCLUDE_DIRS})
else()
  find_path(FIORE_OPENCV_INCLUDE opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
  add_library(fiore_opencv INTERFACE)
  foreach(m core imgproc imgcodecs)
    find_library(FIORE_OPENCV_${m} opencv_${m} REQUIRED)
    target_link_libraries(fiore_opencv INTERFACE ${FIORE_OPENCV_${m}})
  endforeach()
  target_include_directories(fiore_opencv SYSTEM INTERFACE ${FIORE_OPENCV_INCLUDE})
endif()
add_library(fiore::opencv ALIAS fiore_opencv)

if(FIORE_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()

# Mark imported targets' headers as SYSTEM so their warnings are not ours.
foreach(tgt Eigen3::Eigen urdfdom::urdfdom_model tinyxml2::tinyxml2 nlohmann_json::nlohmann_json
            spdlog::spdlog CLI11::CLI11)
  if(TARGET ${tgt})
    get_target_property(_inc ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc)
      set_target_properties(${tgt} PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_inc}")
    endif()
  endif()
endforeach()
