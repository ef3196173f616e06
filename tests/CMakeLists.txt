# The layering the folders promise, checked by their #include lines (docs/design.md,
# Layering): every target sees the repository root, so the compiler alone would not refuse
# a LibTorch header in the gRPC service or a server header in the client. The self-test
# checks that the checker finds each kind of violation.
add_test(NAME layering_includes COMMAND ${SEAM_PYTHON} ${PROJECT_SOURCE_DIR}/scripts/check_layering.py
                                        ${PROJECT_SOURCE_DIR})
add_test(NAME layering_includes_self_test
         COMMAND ${SEAM_PYTHON} ${PROJECT_SOURCE_DIR}/scripts/check_layering.py --self-test)
set_tests_properties(layering_includes layering_includes_self_test PROPERTIES TIMEOUT 60)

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

seam_add_gtest(seam_integration_test
  SOURCES integration/bundle_loading_test.cc integration/parity_test.cc integration/rtc_sampler_test.cc
  LIBS seam_runtime seam_test_support nlohmann_json::nlohmann_json
  PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300)
target_compile_definitions(seam_integration_test PRIVATE SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}")

# The trainer's prompt path (model_export/seam_export/prompt.py) against the server's
# QuantileNormalizer + PromptBuilder, on the committed cases of prompt_parity.json.
seam_add_gtest(prompt_parity_test SOURCES integration/prompt_parity_test.cc
               LIBS seam_preprocess nlohmann_json::nlohmann_json)
target_compile_definitions(prompt_parity_test PRIVATE
  SEAM_PROMPT_PARITY_FILE="${PROJECT_SOURCE_DIR}/model_export/tests/data/prompt_parity.json")

seam_add_gtest(seam_service_test
  SOURCES integration/service_test.cc integration/batching_test.cc integration/access_control_test.cc
          integration/bad_input_matrix_test.cc integration/checkpoint_import_test.cc
          integration/unparsable_request_test.cc integration/model_repository_test.cc
  LIBS seam_service seam_engine seam_client seam_test_support seam_preprocess_test_images
  PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300)
target_compile_definitions(seam_service_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}"
                           SEAM_SERVER_BINARY="$<TARGET_FILE:seam-server>")
add_dependencies(seam_service_test seam-server)

# The real seam-server binary under overload, expiring deadlines, faulty startups and a full
# session table.
seam_add_gtest(seam_robustness_test SOURCES integration/robustness_test.cc LIBS seam_service seam_test_support
               PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300 RUN_SERIAL TRUE)
target_compile_definitions(seam_robustness_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}"
                           SEAM_SERVER_BINARY="$<TARGET_FILE:seam-server>")
add_dependencies(seam_robustness_test seam-server)

# Failover between two seam-server processes, one SIGKILLed mid-run, through PolicyClient.
seam_add_gtest(seam_replica_failover_test SOURCES integration/replica_failover_test.cc LIBS seam_client
               PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 180)
target_compile_definitions(seam_replica_failover_test PRIVATE
                           SEAM_TEST_DATA_DIR="${SEAM_TEST_DATA_DIR}"
                           SEAM_SERVER_BINARY="$<TARGET_FILE:seam-server>")
add_dependencies(seam_replica_failover_test seam-server)

# The real seam-eval binary (tools/seam_eval) against an in-process seam-server on the
# committed bifurcation bundle, and against a fake server for the metadata checks.
seam_add_gtest(seam_eval_end_to_end_test
  SOURCES integration/seam_eval_end_to_end_test.cc
  LIBS seam_eval_support seam_service seam_engine seam_client_testing
  PROPERTIES TIMEOUT 600)
if(TARGET seam_eval_end_to_end_test)
  add_dependencies(seam_eval_end_to_end_test seam-eval)
  target_compile_definitions(seam_eval_end_to_end_test PRIVATE
    SEAM_EVAL_PATH="$<TARGET_FILE:seam-eval>"
    SEAM_BIFURCATION_BUNDLE="${PROJECT_SOURCE_DIR}/model_export/bundles/bifurcation"
    SEAM_EVAL_REPORT_SCRIPT="${PROJECT_SOURCE_DIR}/scripts/eval_report.py")
endif()

# The Python example client against the real server binary.
seam_add_pytest(python_client_e2e FILES ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_python_client_e2e.py
  ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>" "SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}"
  PROPERTIES FIXTURES_REQUIRED test_bundles)

# Every client tool with its defaults (seam-bench load and service, seam-cli infer, seam-eval,
# the Python example) against the real server binary on the committed bifurcation bundle.
seam_add_pytest(tool_defaults FILES ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_tool_defaults.py
  ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>" "SEAM_BENCH_BINARY=$<TARGET_FILE:seam-bench>"
              "SEAM_CLI_BINARY=$<TARGET_FILE:seam-cli>" "SEAM_EVAL_BINARY=$<TARGET_FILE:seam-eval>"
              "SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}"
              "SEAM_BIFURCATION_BUNDLE=${PROJECT_SOURCE_DIR}/model_export/bundles/bifurcation")

# The bad-input matrix through the Python client's stubs, against the real server binary.
seam_add_pytest(python_bad_input FILES ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_python_bad_input.py
  ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>" "SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}"
  PROPERTIES FIXTURES_REQUIRED test_bundles)

# The repository's proto change is backwards compatible: a client of the old contract, and
# seam-cli without version flags, against a repository server.
seam_add_pytest(python_old_client FILES ${CMAKE_CURRENT_SOURCE_DIR}/integration/test_old_client.py
  ENVIRONMENT "SEAM_SERVER_BINARY=$<TARGET_FILE:seam-server>" "SEAM_CLI_BINARY=$<TARGET_FILE:seam-cli>"
              "SEAM_TEST_DATA_DIR=${SEAM_TEST_DATA_DIR}"
  PROPERTIES FIXTURES_REQUIRED test_bundles)

# openpi's WebSocket protocol: the test client, and the endpoint end to end.
add_subdirectory(openpi)

# The client library as an installed CMake package, used by a separate project.
add_test(NAME client_package_config
         COMMAND ${PROJECT_SOURCE_DIR}/tests/package/check_client_package.sh ${CMAKE_BINARY_DIR})
set_tests_properties(client_package_config PROPERTIES TIMEOUT 600)
if(SEAM_FUZZ)
  add_subdirectory(fuzz)
endif()
