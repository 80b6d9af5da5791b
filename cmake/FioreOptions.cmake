# Compiler settings shared by every fiore target (linked through fiore::options).
find_program(FIORE_CCACHE ccache)
if(FIORE_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${FIORE_CCACHE})
endif()

add_library(fiore_options INTERFACE)
add_library(fiore::options ALIAS fiore_options)
target_compile_options(fiore_options INTERFACE -Wall -Wextra -Wshadow=local -Wnon-virtual-dtor)
if(FIORE_WERROR)
  target_compile_options(fiore_options INTERFACE -Werror)
endif()
# The repository root is the include root: #include "core/model.hpp" names the module by path.
target_include_directories(fiore_options INTERFACE ${CMAKE_SOURCE_DIR})
target_compile_definitions(fiore_options INTERFACE
  FIORE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  FIORE_VERSION="${PROJECT_VERSION}")
