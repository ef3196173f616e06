# seam-eval: closed-loop evaluation through a running seam-server, on the client library and
# the bifurcation simulator. No LibTorch: the model runs in the server.
add_library(seam_eval_support
  method_spec.cc
  rollout_runner.cc
  eval_summary.cc
  eval_json.cc)
seam_target_defaults(seam_eval_support)
target_link_libraries(seam_eval_support PUBLIC seam_client seam_guidance_methods seam_sim seam_metrics seam_tool_common
                      nlohmann_json::nlohmann_json Threads::Threads)

add_executable(seam-eval main.cc)
seam_target_defaults(seam-eval)
target_link_libraries(seam-eval PRIVATE seam_eval_support CLI11::CLI11)

# rollout_runner_test drives episodes through the client library's fake server.
seam_add_gtest(seam_eval_test
  SOURCES method_spec_test.cc eval_summary_test.cc eval_json_test.cc rollout_runner_test.cc
  LIBS seam_eval_support seam_client_testing)

# Its end-to-end test starts a real seam-server, so it lives in tests/integration
# (seam_eval_end_to_end_test.cc).

# scripts/eval_report.py and paired_stats.py on small constructed JSON: table rows, the
# paired statistics and written PNGs.
if(SEAM_BUILD_TESTS)
  seam_add_pytest(seam_eval_report_python_test
    FILES ${CMAKE_CURRENT_SOURCE_DIR}/test_eval_report.py ${CMAKE_CURRENT_SOURCE_DIR}/test_paired_stats.py)
endif()
