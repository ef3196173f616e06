cmake_minimum_required(VERSION 3.22)
project(seam_server VERSION 0.1.0 LANGUAGES CXX)

# SEAM Server: a gRPC inference server for flow-matching VLA policies (π0.5) with
# cross-chunk guidance. Every dependency comes from Debian 12's packages.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SEAM_WERROR "Treat compiler warnings as errors" ON)
option(SEAM_BUILD_TESTS "Build the unit and integration tests" ON)
option(SEAM_FUZZ "Build the libFuzzer targets (clang, with SEAM_SANITIZE fuzzer-no-link,address)" OFF)
set(SEAM_SANITIZE "" CACHE STRING "Sanitizers to build with: '', 'address,undefined' or 'thread'")
set(SEAM_PYTHON "/usr/bin/python3" CACHE FILEPATH
    "Python interpreter with torch (Debian's python3-torch), used to export test bundles")

find_package(Torch REQUIRED)
# A CUDA LibTorch (PyTorch's bundled one, or the CUDA distribution) defines torch_cuda;
# Debian's libtorch-dev is CPU-only and the build then targets the CPU alone.
option(SEAM_DISABLE_CUDA "Build for CPU even against a CUDA LibTorch" OFF)
if((TARGET torch_cuda OR TORCH_CUDA_LIBRARIES) AND NOT SEAM_DISABLE_CUDA)
  set(SEAM_WITH_CUDA ON)
  message(STATUS "SEAM: CUDA LibTorch: --device cuda, CUDA graphs and pinned staging are built in")
else()
  set(SEAM_WITH_CUDA OFF)
  message(STATUS "SEAM: CPU LibTorch: building for the CPU (--device cuda is refused at startup)")
endif()
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(Threads REQUIRED)

# Project code gets the strict warning set; third-party headers are included as system
# headers (see seam_add_library) so their warnings do not count against us.
set(SEAM_WARNING_FLAGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
    -Wold-style-cast -Wcast-align -Wunused -Woverloaded-virtual -Wnull-dereference)
if(SEAM_WERROR)
  list(APPEND SEAM_WARNING_FLAGS -Werror)
endif()

if(SEAM_SANITIZE)
  add_compile_options(-fsanitize=${SEAM_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${SEAM_SANITIZE})
endif()

# Torch's imported target does not mark its include dirs as SYSTEM on every CMake;
# force it so -Wshadow etc. inside LibTorch headers stay quiet.
get_target_property(_torch_includes torch INTERFACE_INCLUDE_DIRECTORIES)
if(_torch_includes)
  set_target_properties(torch PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_torch_includes}")
endif()

include(GNUInstallDirs)
function(seam_target_defaults target)
  target_compile_options(${target} PRIVATE ${SEAM_WARNING_FLAGS})
  # Sources include by repository path ("common/status.h"); installed headers keep
  # that layout under include/seam (see client/client_lib's package config). A library's
  # headers include that way too, so its users need the root: PUBLIC. Executables, tests and
  # plugins are linked by nothing, so theirs is PRIVATE. The root being visible everywhere
  # means the compiler cannot enforce the layering; the layering_includes test
  # (scripts/check_layering.py) does, by the #include lines.
  get_target_property(_type ${target} TYPE)
  if(_type STREQUAL "EXECUTABLE" OR _type STREQUAL "MODULE_LIBRARY")
    target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  else()
    target_include_directories(${target} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                               $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/seam>)
  endif()
endfunction()

if(SEAM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

# seam_add_gtest(<target> SOURCES <files> [LIBS <libraries>] [PROPERTIES <ctest properties>])
# A GoogleTest binary with the project's warnings, registered test by test with CTest.
function(seam_add_gtest target)
  if(NOT SEAM_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;PROPERTIES" ${ARGN})
  add_executable(${target} ${ARG_SOURCES})
  seam_target_defaults(${target})
  target_link_libraries(${target} PRIVATE ${ARG_LIBS} GTest::gtest_main)
  if(ARG_PROPERTIES)
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES ${ARG_PROPERTIES})
  else()
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

# seam_add_pytest(<name> FILES <test files> [WORKING_DIRECTORY <dir>] [ENVIRONMENT <VAR=value>...]
#                 [PROPERTIES <ctest properties>])
# One CTest entry running pytest (Debian's python3-pytest, under SEAM_PYTHON) on the files,
# quiet and without a cache folder in the source tree; TIMEOUT defaults to 300 s. ENVIRONMENT
# is its own keyword because its value is a list, which PROPERTIES would split. Every such
# entry carries the label `python`, which the sanitizer stages leave out by label (an
# uninstrumented interpreter, and a name need not say "python").
function(seam_add_pytest name)
  if(NOT SEAM_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "WORKING_DIRECTORY" "FILES;ENVIRONMENT;PROPERTIES" ${ARGN})
  if(NOT ARG_WORKING_DIRECTORY)
    set(ARG_WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  endif()
  add_test(NAME ${name} COMMAND ${SEAM_PYTHON} -m pytest -q -p no:cacheprovider ${ARG_FILES}
           WORKING_DIRECTORY ${ARG_WORKING_DIRECTORY})
  set_tests_properties(${name} PROPERTIES TIMEOUT 300 LABELS python ${ARG_PROPERTIES})
  if(ARG_ENVIRONMENT)
    set_tests_properties(${name} PROPERTIES ENVIRONMENT "${ARG_ENVIRONMENT}")
  endif()
endfunction()

add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(tools)
if(SEAM_BUILD_TESTS)
  add_subdirectory(tests)
endif()
