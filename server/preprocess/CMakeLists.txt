# Observation preprocessing: image decode, resize-with-pad, state normalization, prompt
# tokenization. Pure C++ on Debian's codec and tokenizer libraries: no LibTorch and no gRPC,
# so the service can turn a request into model inputs without touching the runtime.
find_package(PkgConfig REQUIRED)
# Prefixes are ours alone so another directory's pkg_check_modules cannot collide with them.
pkg_check_modules(SEAM_PP_TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
pkg_check_modules(SEAM_PP_PNG REQUIRED IMPORTED_TARGET libpng)
pkg_check_modules(SEAM_PP_SENTENCEPIECE REQUIRED IMPORTED_TARGET sentencepiece)

add_library(seam_preprocess
  image_decoder.cc
  image_resize.cc
  observation_preprocessor.cc
  prompt_builder.cc
  quantile_normalizer.cc
  tokenizer.cc
  isolated_sentencepiece_tokenizer.cc)
seam_target_defaults(seam_preprocess)
# seam_manifest is torch-free; only BundleManifest (PreprocessorConfig::FromManifest) is used.
target_link_libraries(seam_preprocess
  PUBLIC seam_common seam_manifest
  PRIVATE PkgConfig::SEAM_PP_TURBOJPEG PkgConfig::SEAM_PP_PNG)

# The gRPC server's SentencePiece: a plugin that alone links libsentencepiece, dlopened into
# its own symbol scope by IsolatedSentencePieceTokenizer (see sentencepiece_plugin_abi.h).
add_library(seam_sentencepiece_plugin MODULE sentencepiece_plugin.cc)
seam_target_defaults(seam_sentencepiece_plugin)
set_target_properties(seam_sentencepiece_plugin PROPERTIES PREFIX "lib"
                      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
target_link_libraries(seam_sentencepiece_plugin PRIVATE PkgConfig::SEAM_PP_SENTENCEPIECE)
target_link_libraries(seam_preprocess PRIVATE ${CMAKE_DL_LIBS})
target_compile_definitions(seam_preprocess PRIVATE
  SEAM_SENTENCEPIECE_PLUGIN_BUILD_PATH="$<TARGET_FILE:seam_sentencepiece_plugin>")
add_dependencies(seam_preprocess seam_sentencepiece_plugin)
install(TARGETS seam_sentencepiece_plugin LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})

# Encoders for tests and the benchmark: real JPEG/PNG bytes made with the same libraries.
add_library(seam_preprocess_test_images STATIC test_images.cc)
seam_target_defaults(seam_preprocess_test_images)
target_link_libraries(seam_preprocess_test_images
  PUBLIC seam_common
  PRIVATE PkgConfig::SEAM_PP_TURBOJPEG PkgConfig::SEAM_PP_PNG)

if(SEAM_BUILD_TESTS)
  seam_add_gtest(seam_preprocess_test
    SOURCES image_decoder_test.cc image_resize_test.cc observation_preprocessor_test.cc prompt_builder_test.cc
            quantile_normalizer_test.cc tokenizer_test.cc
    LIBS seam_preprocess seam_preprocess_test_images)

  # The SentencePiece test trains a tiny model in-process (libsentencepiece_train, part of
  # libsentencepiece-dev), so it needs no model file and no Python, and checks the server's
  # IsolatedSentencePieceTokenizer (through the built plugin) and the plugin's C ABI (its
  # source compiled in, so the sanitizer builds, which cannot dlopen it, still run it)
  # against libsentencepiece. Its own executable keeps libsentencepiece out of every other
  # test process: Debian's libsentencepiece must not share a process with gRPC's protobuf.
  seam_add_gtest(seam_sentencepiece_test SOURCES isolated_sentencepiece_tokenizer_test.cc sentencepiece_plugin.cc
                 LIBS seam_preprocess PkgConfig::SEAM_PP_SENTENCEPIECE)
  add_dependencies(seam_sentencepiece_test seam_sentencepiece_plugin)
endif()

find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(preprocess_benchmark preprocess_benchmark.cc)
  seam_target_defaults(preprocess_benchmark)
  target_link_libraries(preprocess_benchmark PRIVATE seam_preprocess seam_preprocess_test_images
                        benchmark::benchmark)
endif()
