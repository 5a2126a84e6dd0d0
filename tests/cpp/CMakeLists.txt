find_package(GTest REQUIRED)
include(GoogleTest)

# Both test binaries replace the global operator new (support/allocation_counter.cpp) to measure what decoding
# a damaged packet or snapshot allocates.

add_executable(primctl_tests
  common/test_settings_table.cpp
  segmentation/test_preprocessor.cpp
  segmentation/test_window_distances.cpp
  segmentation/test_online_viterbi.cpp
  segmentation/test_segmenter.cpp
  hmm/test_gaussian_hmm.cpp
  hmm/test_exemplar_generation.cpp
  clustering/test_primitive_tree.cpp
  graph/test_primitive_graph.cpp
  engine/test_learner.cpp
  engine/test_recognizer.cpp
  engine/test_snapshot.cpp
  engine/test_robot_tracker.cpp
  kinematics/test_ik_tree_system.cpp
  kinematics/test_marker_ik.cpp
  kinematics/test_calibration.cpp
  kinematics/test_retarget.cpp
  support/allocation_counter.cpp
)
target_link_libraries(primctl_tests PRIVATE primctl::core primctl_reference primctl_warnings GTest::gtest GTest::gtest_main)
target_compile_definitions(primctl_tests PRIVATE PRIMCTL_MODELS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../python/primctl/data/models")
gtest_discover_tests(primctl_tests DISCOVERY_MODE PRE_TEST)

# A field a settings struct has and its table lacks is a compile error (settings_table.hpp): built on demand
# by the test, which expects the build to fail with the table's message.
add_executable(settings_missing_field EXCLUDE_FROM_ALL common/missing_field.cpp)
target_link_libraries(settings_missing_field PRIVATE primctl::core)
add_test(NAME SettingsTable.AFieldMissingFromItsTableDoesNotCompile
         COMMAND ${CMAKE_COMMAND} --build ${CMAKE_BINARY_DIR} --target settings_missing_field)
set_tests_properties(SettingsTable.AFieldMissingFromItsTableDoesNotCompile PROPERTIES
                     PASS_REGULAR_EXPRESSION "every field of a settings struct must be in its table")

# primd without LCM sockets: its input handling (wire walker, value checks, frame numbering, anomaly reports,
# the handler barrier), its configuration and the engine node.
if(TARGET primd_support)
  add_executable(primd_tests
    support/allocation_counter.cpp
    primd/test_wire.cpp
    primd/test_frame_check.cpp
    primd/test_frame_clock.cpp
    primd/test_anomalies.cpp
    primd/test_config.cpp
    primd/test_segment_queue.cpp
    primd/test_model_exchange.cpp
    primd/test_engine_node.cpp
  )
  target_link_libraries(primd_tests PRIVATE primd_support primctl::core primctl_reference primctl_warnings GTest::gtest GTest::gtest_main)
  target_compile_definitions(primd_tests PRIVATE PRIMCTL_MODELS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../python/primctl/data/models")
  gtest_discover_tests(primd_tests DISCOVERY_MODE PRE_TEST)
endif()
