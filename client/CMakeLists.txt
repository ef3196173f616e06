# client/: the client library (metrics and, later, the gRPC client), then the tools.
add_subdirectory(metrics)
add_subdirectory(sim)
add_subdirectory(client_lib)
add_subdirectory(tools)

# The Python example client's tests (stub generation and request building, no server).
seam_add_pytest(seam_client_python_test FILES ${CMAKE_CURRENT_SOURCE_DIR}/python/test_seam_client.py
                WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
