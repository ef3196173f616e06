# The openpi-protocol test client (openpi_wire.py: openpi's msgpack_numpy encoding and a
# websocket-client connection), checked without a server: its encoding against the exact
# maps openpi-client sends, its client against an in-process fake WebSocket server.
seam_add_pytest(openpi_wire FILES ${CMAKE_CURRENT_SOURCE_DIR}/test_openpi_wire.py)

# seam-server's openpi endpoint end to end: the real binary on the tiny bundle, openpi_wire
# as the client, the Python gRPC client for the parity check.
seam_add_pytest(openpi_endpoint FILES ${CMAKE_CURRENT_SOURCE_DIR}/test_openpi_endpoint.py
  ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>" "SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}"
  PROPERTIES FIXTURES_REQUIRED test_bundles)
