# client/: the client library (metrics and, later, the gRPC client), then the tools.
add_subdirectory(metrics)
add_subdirectory(sim)
add_subdirectory(client_lib)
add_subdirectory(tools)

# The Python example client's tests (stub generation and request building, no server).
if(SEAM_BUILD_TESTS)
  add_test(NAME seam_client_python_test
           COMMAND ${SEAM_PYTHON} -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/python/test_seam_client.py
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(seam_client_python_test PROPERTIES TIMEOUT 300)
endif()
