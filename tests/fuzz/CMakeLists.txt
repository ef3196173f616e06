# libFuzzer targets over request validation and observation preprocessing (docs/testing.md, Fuzzing).
# Added by tests/CMakeLists.txt when SEAM_FUZZ is ON (default OFF). Needs clang (Debian's
# clang-14 with libclang-rt-14-dev for libFuzzer) and the whole tree instrumented for
# coverage and the sanitizers, which SEAM_SANITIZE does for every target:
#   cmake -S . -B build-fuzz -G Ninja -DCMAKE_CXX_COMPILER=clang++-14 \
#         -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSEAM_FUZZ=ON \
#         -DSEAM_SANITIZE=fuzzer-no-link,address,undefined
#   cmake --build build-fuzz -j2 --target fuzz_infer_request fuzz_image_decoder
# Neither target links LibTorch or loads a model.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "SEAM_FUZZ needs clang for libFuzzer; configure with "
                      "-DCMAKE_CXX_COMPILER=clang++-14 (Debian packages clang-14, libclang-rt-14-dev)")
endif()
if(NOT SEAM_SANITIZE MATCHES "fuzzer-no-link" OR NOT SEAM_SANITIZE MATCHES "address")
  message(FATAL_ERROR "SEAM_FUZZ needs the libraries instrumented too: configure with "
                      "-DSEAM_SANITIZE=fuzzer-no-link,address,undefined (got '${SEAM_SANITIZE}')")
endif()

# The seed corpora, generated at build time (nothing binary is committed).
add_executable(make_seed_corpus make_seed_corpus.cc)
seam_target_defaults(make_seed_corpus)
target_link_libraries(make_seed_corpus PRIVATE seam_proto seam_preprocess_test_images)
set(SEAM_FUZZ_CORPUS_DIR ${CMAKE_CURRENT_BINARY_DIR}/corpus)
add_custom_command(OUTPUT ${SEAM_FUZZ_CORPUS_DIR}/.generated
                   COMMAND make_seed_corpus ${SEAM_FUZZ_CORPUS_DIR}
                   COMMAND ${CMAKE_COMMAND} -E touch ${SEAM_FUZZ_CORPUS_DIR}/.generated
                   DEPENDS make_seed_corpus
                   COMMENT "Writing the fuzz seed corpora into ${SEAM_FUZZ_CORPUS_DIR}")
add_custom_target(fuzz_seed_corpus DEPENDS ${SEAM_FUZZ_CORPUS_DIR}/.generated)

# seam_fuzz_target(<name> SOURCES <files> LIBS <libraries>): a libFuzzer binary with the
# project's warnings, its seed corpus built alongside, and a CTest test that replays the
# seeds once and requires every one to be accepted (a regression check, not a fuzzing run).
function(seam_fuzz_target name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES} sanitizer_defaults.cc)
  seam_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(${name} fuzz_seed_corpus)
  add_test(NAME ${name}_seeds COMMAND ${name} -runs=0 ${SEAM_FUZZ_CORPUS_DIR}/${name})
  set_tests_properties(${name}_seeds PROPERTIES TIMEOUT 120 ENVIRONMENT SEAM_FUZZ_REQUIRE_ACCEPT=1)
endfunction()

# request_validator.cc and request_parsing.cc are compiled in directly: their library,
# seam_service, also holds the gRPC server, which the fuzzer must not link (and seam_service
# links no LibTorch).
seam_fuzz_target(fuzz_infer_request
  SOURCES fuzz_infer_request.cc ${PROJECT_SOURCE_DIR}/server/service/request_validator.cc
          ${PROJECT_SOURCE_DIR}/server/service/request_parsing.cc
  LIBS seam_proto seam_guidance_methods seam_preprocess seam_manifest seam_guidance seam_common)
seam_fuzz_target(fuzz_image_decoder
  SOURCES fuzz_image_decoder.cc
  LIBS seam_preprocess seam_common)
