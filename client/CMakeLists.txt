# client/: what a robot installs: the client library, seam-cli and the Python client. The
# lab (simulator, evaluator, benchmarks, results) is in tools/.
add_subdirectory(client_lib)
add_subdirectory(seam_cli)

# The Python example client's tests (stub generation and request building, no server).
seam_add_pytest(seam_client_python_test FILES ${CMAKE_CURRENT_SOURCE_DIR}/python/test_seam_client.py
                WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
