# The C++ example of a lab's own program on primctl's bus, built against the generated message types and LCM
# alone (tests/py/test_examples.py runs it).
add_executable(listen_events cpp/listen_events.cpp)
add_dependencies(listen_events primctl_lcmtypes)
target_include_directories(listen_events PRIVATE ${lcm_out}/cpp)
target_link_libraries(listen_events PRIVATE PkgConfig::LCM primctl_warnings)
