cmake_minimum_required(VERSION 3.18)
# The version comes from pyproject.toml through scikit-build-core (SKBUILD_PROJECT_VERSION); a plain CMake
# build (e.g. for ctest alone) reads it from there too.
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(primctl_version ${SKBUILD_PROJECT_VERSION})
else()
  file(STRINGS ${CMAKE_CURRENT_LIST_DIR}/../pyproject.toml version_line REGEX "^version = ")
  string(REGEX REPLACE "^version = \"([^\"]+)\"" "\\1" primctl_version "${version_line}")
endif()
project(primctl VERSION ${primctl_version} LANGUAGES CXX)

option(PRIMCTL_BUILD_TESTS "Build the GoogleTest suite (tests/cpp) for ctest" OFF)
if(DEFINED SKBUILD)
  set(primctl_python_default ON)
else()
  set(primctl_python_default OFF)
endif()
option(PRIMCTL_BUILD_PYTHON "Build the pybind11 module" ${primctl_python_default})
option(PRIMCTL_BUILD_BENCHMARKS "Build the C++ benchmarks (benchmarks/)" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# KDL's config file gives variables, not a target.
find_package(orocos_kdl REQUIRED)
find_package(urdfdom REQUIRED)

add_library(primctl_warnings INTERFACE)
target_compile_options(primctl_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)

add_library(primctl_core STATIC
  src/segmentation/preprocessor.cpp
  src/segmentation/window_distances.cpp
  src/segmentation/online_viterbi.cpp
  src/segmentation/segmenter.cpp
  src/hmm/gaussian_hmm.cpp
  src/clustering/primitive_tree.cpp
  src/graph/primitive_graph.cpp
  src/engine/learner.cpp
  src/engine/marker_learner.cpp
  src/kinematics/body_model.cpp
  src/kinematics/marker_ik.cpp
)
add_library(primctl::core ALIAS primctl_core)
target_include_directories(primctl_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(primctl_core SYSTEM PUBLIC ${orocos_kdl_INCLUDE_DIRS})
target_link_libraries(primctl_core PUBLIC Eigen3::Eigen ${orocos_kdl_LIBRARIES} urdfdom::urdfdom_model
                      PRIVATE primctl_warnings)
target_compile_options(primctl_core PRIVATE -O3)

if(PRIMCTL_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 2.12 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    bindings/module.cpp
    bindings/bind_segmentation.cpp
    bindings/bind_hmm.cpp
    bindings/bind_clustering.cpp
    bindings/bind_graph.cpp
    bindings/bind_engine.cpp
    bindings/bind_kinematics.cpp
  )
  target_link_libraries(_core PRIVATE primctl::core primctl_warnings)
  target_compile_definitions(_core PRIVATE PRIMCTL_VERSION="${PROJECT_VERSION}")
  install(TARGETS _core LIBRARY DESTINATION primctl)
endif()

if(PRIMCTL_BUILD_TESTS OR PRIMCTL_BUILD_BENCHMARKS)
  # Slow reference implementations shared by the tests and the benchmarks.
  add_library(primctl_reference INTERFACE)
  target_include_directories(primctl_reference INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/../tests/cpp)
  target_link_libraries(primctl_reference INTERFACE primctl::core)
endif()

if(PRIMCTL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../tests/cpp ${CMAKE_CURRENT_BINARY_DIR}/tests)
endif()

if(PRIMCTL_BUILD_BENCHMARKS)
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../benchmarks ${CMAKE_CURRENT_BINARY_DIR}/benchmarks)
endif()
