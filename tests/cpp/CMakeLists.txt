find_package(GTest REQUIRED)
include(GoogleTest)

# Both test binaries replace the global operator new (support/allocation_counter.cpp) to measure what decoding
# a damaged packet or snapshot allocates.

add_executable(primctl_tests
  segmentation/test_preprocessor.cpp
  segmentation/test_window_distances.cpp
  segmentation/test_online_viterbi.cpp
  segmentation/test_segmenter.cpp
  hmm/test_gaussian_hmm.cpp
  clustering/test_primitive_tree.cpp
  graph/test_primitive_graph.cpp
  engine/test_learner.cpp
  engine/test_snapshot.cpp
  kinematics/test_marker_ik.cpp
  support/allocation_counter.cpp
)
target_link_libraries(primctl_tests PRIVATE primctl::core primctl_reference primctl_warnings GTest::gtest GTest::gtest_main)
target_compile_definitions(primctl_tests PRIVATE PRIMCTL_MODELS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../python/primctl/data/models")
gtest_discover_tests(primctl_tests DISCOVERY_MODE PRE_TEST)

# primd without LCM sockets: its input handling (wire walker, value checks, frame numbering, anomaly reports,
# the handler barrier) and the engine node.
if(TARGET primd_support)
  add_executable(primd_tests
    support/allocation_counter.cpp
    primd/test_wire.cpp
    primd/test_frame_check.cpp
    primd/test_frame_clock.cpp
    primd/test_anomalies.cpp
    primd/test_segment_queue.cpp
    primd/test_engine_node.cpp
  )
  target_link_libraries(primd_tests PRIVATE primd_support primctl::core primctl_reference primctl_warnings GTest::gtest GTest::gtest_main)
  target_compile_definitions(primd_tests PRIVATE PRIMCTL_MODELS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/../../python/primctl/data/models")
  gtest_discover_tests(primd_tests DISCOVERY_MODE PRE_TEST)
endif()
