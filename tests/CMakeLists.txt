# Test support shared by unit tests (beside their sources) and the integration tests here.
add_library(seam_test_support INTERFACE)
target_include_directories(seam_test_support INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(seam_test_support INTERFACE seam_runtime torch)

# The tiny bundle, its fault-injected variants and the Python parity fixture are exported
# by model_export at test time (a CTest fixture), never committed.
set(SEAM_TEST_DATA_DIR ${CMAKE_BINARY_DIR}/test_data)
add_test(NAME export_test_bundles
         COMMAND ${PROJECT_SOURCE_DIR}/scripts/make_test_bundles.sh ${SEAM_TEST_DATA_DIR})
set_tests_properties(export_test_bundles PROPERTIES
                     FIXTURES_SETUP test_bundles TIMEOUT 600
                     ENVIRONMENT "SEAM_PYTHON=${SEAM_PYTHON}")

add_executable(seam_integration_test
  integration/bundle_loading_test.cc
  integration/parity_test.cc
  integration/rtc_sampler_test.cc)
seam_target_defaults(seam_integration_test)
target_link_libraries(seam_integration_test PRIVATE seam_runtime seam_test_support
                      nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(seam_integration_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}")
gtest_discover_tests(seam_integration_test DISCOVERY_TIMEOUT 60
                     PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300)

# The trainer's prompt path (model_export/seam_export/prompt.py) against the server's
# QuantileNormalizer + PromptBuilder, on the committed cases of prompt_parity.json.
seam_add_gtest(prompt_parity_test SOURCES integration/prompt_parity_test.cc
               LIBS seam_preprocess nlohmann_json::nlohmann_json)
target_compile_definitions(prompt_parity_test PRIVATE
  SEAM_PROMPT_PARITY_FILE="${PROJECT_SOURCE_DIR}/model_export/tests/data/prompt_parity.json")

add_executable(seam_service_test integration/service_test.cc integration/batching_test.cc
                                 integration/access_control_test.cc integration/bad_input_matrix_test.cc
                                 integration/checkpoint_import_test.cc)
seam_target_defaults(seam_service_test)
target_link_libraries(seam_service_test PRIVATE seam_service seam_client seam_test_support
                      seam_preprocess_test_images GTest::gtest_main)
target_compile_definitions(seam_service_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}"
                           SEAM_SERVER_BINARY="$<TARGET_FILE:seam-server>")
add_dependencies(seam_service_test seam-server)
gtest_discover_tests(seam_service_test DISCOVERY_TIMEOUT 60
                     PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300)

# The real seam-server binary under overload, expiring deadlines, faulty startups and a full
# session table.
add_executable(seam_robustness_test integration/robustness_test.cc)
seam_target_defaults(seam_robustness_test)
target_link_libraries(seam_robustness_test PRIVATE seam_service seam_test_support GTest::gtest_main)
target_compile_definitions(seam_robustness_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}"
                           SEAM_SERVER_BINARY="$<TARGET_FILE:seam-server>")
add_dependencies(seam_robustness_test seam-server)
gtest_discover_tests(seam_robustness_test DISCOVERY_TIMEOUT 60
                     PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300 RUN_SERIAL TRUE)

# Failover between two seam-server processes, one SIGKILLed mid-run, through PolicyClient.
add_executable(seam_replica_failover_test integration/replica_failover_test.cc)
seam_target_defaults(seam_replica_failover_test)
target_link_libraries(seam_replica_failover_test PRIVATE seam_client GTest::gtest_main)
target_compile_definitions(seam_replica_failover_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}"
                           SEAM_SERVER_BINARY="$<TARGET_FILE:seam-server>")
add_dependencies(seam_replica_failover_test seam-server)
gtest_discover_tests(seam_replica_failover_test DISCOVERY_TIMEOUT 60
                     PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 180)

# The Python example client against the real server binary.
add_test(NAME python_client_e2e
         COMMAND ${SEAM_PYTHON} -m pytest -q -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_python_client_e2e.py)
set_tests_properties(python_client_e2e PROPERTIES
                     FIXTURES_REQUIRED test_bundles TIMEOUT 300
                     ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>;SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}")

# The bad-input matrix through the Python client's stubs, against the real server binary.
add_test(NAME python_bad_input
         COMMAND ${SEAM_PYTHON} -m pytest -q -p no:cacheprovider
                 ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_python_bad_input.py)
set_tests_properties(python_bad_input PROPERTIES
                     FIXTURES_REQUIRED test_bundles TIMEOUT 300
                     ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>;SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}")

# The client library as an installed CMake package, used by a separate project.
add_test(NAME client_package_config
         COMMAND ${PROJECT_SOURCE_DIR}/tests/package/check_client_package.sh ${CMAKE_BINARY_DIR})
set_tests_properties(client_package_config PROPERTIES TIMEOUT 600)
if(SEAM_FUZZ)
  add_subdirectory(fuzz)
endif()
