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
# The benchmarks are for developers (scripts/build.sh turns them on): `pip install .` does not build them.
option(PRIMCTL_BUILD_BENCHMARKS "Build the C++ benchmarks (benchmarks/)" OFF)
option(PRIMCTL_BUILD_ENGINE "Build primd (the LCM engine process) and the LCM message types" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
if(PRIMCTL_BUILD_PYTHON)
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
else()
  find_package(Python 3.11 COMPONENTS Interpreter)
endif()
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
  src/hmm/exemplar_generation.cpp
  src/clustering/primitive_tree.cpp
  src/graph/primitive_graph.cpp
  src/engine/learner.cpp
  src/engine/recognizer.cpp
  src/engine/marker_learner.cpp
  src/engine/robot_tracker.cpp
  src/engine/snapshot.cpp
  src/kinematics/body_model.cpp
  src/kinematics/ik_tree_system.cpp
  src/kinematics/marker_ik.cpp
  src/kinematics/calibration.cpp
  src/kinematics/joint_centres.cpp
  src/kinematics/retarget.cpp
)
add_library(primctl::core ALIAS primctl_core)
target_include_directories(primctl_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(primctl_core SYSTEM PUBLIC ${orocos_kdl_INCLUDE_DIRS})
target_link_libraries(primctl_core PUBLIC Eigen3::Eigen ${orocos_kdl_LIBRARIES} urdfdom::urdfdom_model
                      PRIVATE primctl_warnings)
target_compile_options(primctl_core PRIVATE -O3)

if(PRIMCTL_BUILD_PYTHON)
  find_package(pybind11 2.12 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    bindings/module.cpp
    bindings/bind_segmentation.cpp
    bindings/bind_hmm.cpp
    bindings/bind_clustering.cpp
    bindings/bind_graph.cpp
    bindings/bind_engine.cpp
    bindings/bind_kinematics.cpp
    bindings/bind_retarget.cpp
  )
  target_link_libraries(_core PRIVATE primctl::core primctl_warnings)
  target_compile_definitions(_core PRIVATE PRIMCTL_VERSION="${PROJECT_VERSION}")
  install(TARGETS _core LIBRARY DESTINATION primctl)
endif()

if(PRIMCTL_BUILD_ENGINE)
  # LCM messages are defined once in lcmtypes/*.lcm and generated here for C++ (primd), Python (primctl_msgs)
  # and Java (the jar lcm-spy decodes them with). lcm-gen comes from the lcm wheel: Debian's 1.3 emits broken
  # Python for boolean arrays.
  get_filename_component(primctl_python_bin "${Python_EXECUTABLE}" DIRECTORY)
  find_program(PRIMCTL_LCM_GEN lcm-gen HINTS "${primctl_python_bin}" "${CMAKE_CURRENT_SOURCE_DIR}/../.venv/bin"
               NO_DEFAULT_PATH)
  find_program(PRIMCTL_LCM_GEN lcm-gen)
  if(NOT PRIMCTL_LCM_GEN)
    message(FATAL_ERROR "lcm-gen not found: install the lcm wheel (pip install 'lcm>=1.5') or set PRIMCTL_LCM_GEN")
  endif()
  execute_process(COMMAND "${PRIMCTL_LCM_GEN}" --version OUTPUT_VARIABLE lcm_gen_version)
  if(NOT lcm_gen_version MATCHES "lcm-gen 1\\.([5-9]|[1-9][0-9])")
    message(FATAL_ERROR "${PRIMCTL_LCM_GEN} is '${lcm_gen_version}': primctl needs lcm-gen >= 1.5 (the lcm wheel)")
  endif()
  get_filename_component(lcm_gen_dir "${PRIMCTL_LCM_GEN}" DIRECTORY)
  # The wheel keeps lcm.jar in the site-packages/share/java of the Python it was installed for (the one beside
  # lcm-gen when there is one).
  set(lcm_python "${Python_EXECUTABLE}")
  if(EXISTS "${lcm_gen_dir}/python")
    set(lcm_python "${lcm_gen_dir}/python")
  endif()
  execute_process(COMMAND "${lcm_python}" -c "import sysconfig; print(sysconfig.get_paths()['purelib'])"
                  OUTPUT_VARIABLE python_site OUTPUT_STRIP_TRAILING_WHITESPACE)
  find_file(PRIMCTL_LCM_JAR lcm.jar HINTS "${python_site}/share/java" "${lcm_gen_dir}/../share/java" /usr/share/java
            NO_DEFAULT_PATH)
  if(NOT PRIMCTL_LCM_JAR)
    message(FATAL_ERROR "lcm.jar not found (looked in ${python_site}/share/java): install the lcm wheel")
  endif()
  find_package(Java 11 COMPONENTS Development REQUIRED)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(LCM REQUIRED IMPORTED_TARGET lcm)

  file(GLOB primctl_lcm_types CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/../lcmtypes/*.lcm)
  set(lcm_out ${CMAKE_CURRENT_BINARY_DIR}/lcmtypes)
  set(lcm_cpp_headers "")
  set(lcm_java_sources "")
  set(lcm_python_sources ${lcm_out}/python/primctl_msgs/__init__.py)
  foreach(type_file ${primctl_lcm_types})
    get_filename_component(type_name "${type_file}" NAME_WE)
    string(REGEX REPLACE "^primctl_msgs_" "" type_name "${type_name}")
    list(APPEND lcm_cpp_headers ${lcm_out}/cpp/primctl_msgs/${type_name}.hpp)
    list(APPEND lcm_java_sources ${lcm_out}/java/primctl_msgs/${type_name}.java)
    list(APPEND lcm_python_sources ${lcm_out}/python/primctl_msgs/${type_name}.py)
  endforeach()
  add_custom_command(
    OUTPUT ${lcm_cpp_headers} ${lcm_java_sources} ${lcm_python_sources}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${lcm_out}/cpp ${lcm_out}/java ${lcm_out}/python
    COMMAND "${PRIMCTL_LCM_GEN}" --cpp --cpp-std=c++11 --cpp-hpath ${lcm_out}/cpp --java --jpath ${lcm_out}/java
            --python --ppath ${lcm_out}/python ${primctl_lcm_types}
    DEPENDS ${primctl_lcm_types}
    COMMENT "Generating LCM types (C++, Java, Python)")
  set(lcm_jar ${lcm_out}/primctl_msgs.jar)
  add_custom_command(
    OUTPUT ${lcm_jar}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${lcm_out}/classes
    COMMAND ${Java_JAVAC_EXECUTABLE} -nowarn -cp "${PRIMCTL_LCM_JAR}" -d ${lcm_out}/classes ${lcm_java_sources}
    COMMAND ${Java_JAR_EXECUTABLE} cf ${lcm_jar} -C ${lcm_out}/classes .
    DEPENDS ${lcm_java_sources}
    COMMENT "Packing the LCM types for lcm-spy")
  add_custom_target(primctl_lcmtypes ALL DEPENDS ${lcm_cpp_headers} ${lcm_jar} ${lcm_python_sources})

  # The wire layouts of the same .lcm files as field tables, for primd's bounds-checking pre-decoder.
  if(NOT Python_EXECUTABLE)
    message(FATAL_ERROR "primd's wire layouts are generated by a Python script: no Python interpreter found")
  endif()
  set(wire_layouts ${lcm_out}/cpp/primd_wire_layouts.hpp)
  add_custom_command(
    OUTPUT ${wire_layouts}
    COMMAND "${Python_EXECUTABLE}" ${CMAKE_CURRENT_SOURCE_DIR}/primd/wire_layouts.py
            ${wire_layouts} ${primctl_lcm_types}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/primd/wire_layouts.py ${primctl_lcm_types}
    COMMENT "Generating the LCM wire layouts (primd_wire_layouts.hpp)")
  # The channel and command names, defined once in python/primctl/live/names.py, as C++ constants.
  set(names_source ${CMAKE_CURRENT_SOURCE_DIR}/../python/primctl/live/names.py)
  set(primd_names ${lcm_out}/cpp/primd_names.hpp)
  add_custom_command(
    OUTPUT ${primd_names}
    COMMAND "${Python_EXECUTABLE}" ${CMAKE_CURRENT_SOURCE_DIR}/primd/names_header.py ${primd_names} ${names_source}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/primd/names_header.py ${names_source}
    COMMENT "Generating the channel and command names (primd_names.hpp)")
  add_custom_target(primd_wire_layouts DEPENDS ${wire_layouts} ${primd_names} ${lcm_cpp_headers})

  # primd without LCM sockets (the engine node and what it does with a packet: wire check, value checks, frame
  # numbering, anomaly reports): a library of its own so that gtest can drive it.
  add_library(primd_support STATIC primd/wire.cpp primd/frame_check.cpp primd/frame_clock.cpp primd/anomalies.cpp
              primd/config.cpp primd/segment_queue.cpp primd/learning_thread.cpp primd/engine_node.cpp)
  add_dependencies(primd_support primd_wire_layouts primctl_lcmtypes)
  target_include_directories(primd_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/primd ${lcm_out}/cpp)
  find_package(Threads REQUIRED)
  target_link_libraries(primd_support PUBLIC primctl::core PkgConfig::LCM Threads::Threads PRIVATE primctl_warnings)

  add_executable(primd primd/main.cpp)
  target_link_libraries(primd PRIVATE primd_support primctl::core PkgConfig::LCM primctl_warnings)
  # The settings primd would run with, printed back from its configuration file (the round-trip test).
  add_executable(primd-settings primd/print_settings.cpp)
  target_link_libraries(primd-settings PRIVATE primd_support primctl::core primctl_warnings)
  if(DEFINED SKBUILD)
    install(TARGETS primd primd-settings DESTINATION ${SKBUILD_SCRIPTS_DIR})
    install(DIRECTORY ${lcm_out}/python/primctl_msgs DESTINATION .)
    install(FILES ${lcm_jar} DESTINATION ${SKBUILD_DATA_DIR}/share/primctl)
  endif()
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
  if(PRIMCTL_BUILD_ENGINE)  # (the C++ example on the bus, which a test runs)
    add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../examples ${CMAKE_CURRENT_BINARY_DIR}/examples)
  endif()
endif()

if(PRIMCTL_BUILD_BENCHMARKS)
  add_subdirectory(${CMAKE_CURRENT_SOURCE_DIR}/../benchmarks ${CMAKE_CURRENT_BINARY_DIR}/benchmarks)
endif()
