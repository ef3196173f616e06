# The bifurcation suite: the 2-D simulator, its ten tasks, the scripted planner and the
# top-view camera (seam_sim), the demonstration file and SVG drawing (seam_sim_demos), the generator tool
# (seam-demos) and a C API for Python's ctypes (libseam_sim_c.so). Torch-free, gRPC-free.

add_library(seam_sim bifurcation_sim.cc top_view.cc)
seam_target_defaults(seam_sim)
target_link_libraries(seam_sim PUBLIC seam_common)

add_library(seam_sim_demos demo_file.cc demo_svg.cc)
seam_target_defaults(seam_sim_demos)
target_link_libraries(seam_sim_demos PUBLIC seam_sim PRIVATE nlohmann_json::nlohmann_json)

add_executable(seam-demos seam_demos_main.cc)
seam_target_defaults(seam-demos)
target_link_libraries(seam-demos PRIVATE seam_sim_demos CLI11::CLI11)

# libseam_sim_c.so exports only the C functions. It compiles the simulator (and the Status
# helpers it calls) itself, position-independent, rather than linking the static
# libraries, which are built without -fPIC.
add_library(seam_sim_c SHARED sim_c_api.cc bifurcation_sim.cc top_view.cc
            ${PROJECT_SOURCE_DIR}/common/status.cc)
seam_target_defaults(seam_sim_c)
set_target_properties(seam_sim_c PROPERTIES OUTPUT_NAME seam_sim_c CXX_VISIBILITY_PRESET hidden
                      VISIBILITY_INLINES_HIDDEN ON)

seam_add_gtest(seam_sim_test SOURCES bifurcation_sim_test.cc top_view_test.cc LIBS seam_sim)
seam_add_gtest(seam_sim_demos_test SOURCES demo_file_test.cc LIBS seam_sim_demos nlohmann_json::nlohmann_json)

if(SEAM_BUILD_TESTS)
  # A small demonstration file for the ctypes test, planned by the real tool.
  add_test(NAME seam_sim_c_api_demos
           COMMAND seam-demos --out ${CMAKE_CURRENT_BINARY_DIR}/c_api_test_demos.json
                   --episodes-per-task 4 --seed 11)
  set_tests_properties(seam_sim_c_api_demos PROPERTIES FIXTURES_SETUP seam_sim_c_api_demos)
  seam_add_pytest(seam_sim_c_api_python_test FILES ${CMAKE_CURRENT_SOURCE_DIR}/test_sim_c_api.py
    ENVIRONMENT "SEAM_SIM_C_LIB=$<TARGET_FILE:seam_sim_c>"
                "SEAM_SIM_DEMOS=${CMAKE_CURRENT_BINARY_DIR}/c_api_test_demos.json"
    PROPERTIES FIXTURES_REQUIRED seam_sim_c_api_demos TIMEOUT 120)
endif()
