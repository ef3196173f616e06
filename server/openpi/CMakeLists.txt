# The torch-free half of the openpi endpoint (openpi's WebSocket/msgpack protocol): the wire
# format, and decoding an openpi observation into a seam.v1 Observation. No LibTorch, no
# gRPC server code; the WebSocket server links it.
if(NOT TARGET msgpackc-cxx)
  # Debian's libmsgpack-cxx-dev installs its config as cmake/msgpackc-cxx/msgpack-config.cmake
  # (package "msgpack", target msgpackc-cxx). GLOBAL so sibling directories can link it too.
  find_package(msgpack 4.1 CONFIG REQUIRED GLOBAL)
endif()

# openpi's wire format (msgpack_numpy arrays, the metadata, observation and result frames)
# for every C++ party to it: the endpoint, seam-bench's openpi transport and the tests.
# msgpack-c++ and common/ only: no proto, no gRPC, no LibTorch.
add_library(seam_openpi_wire openpi_wire.cc)
seam_target_defaults(seam_openpi_wire)
target_link_libraries(seam_openpi_wire PUBLIC seam_common msgpackc-cxx)
# Only msgpack-c++'s optional Boost adaptors need Boost, and nothing here uses them. PUBLIC:
# every translation unit that includes <msgpack.hpp> through this library must agree.
target_compile_definitions(seam_openpi_wire PUBLIC MSGPACK_NO_BOOST)

add_library(seam_openpi_codec openpi_observation.cc)
seam_target_defaults(seam_openpi_codec)
target_link_libraries(seam_openpi_codec PUBLIC seam_openpi_wire seam_common seam_proto)

seam_add_gtest(seam_openpi_codec_test SOURCES openpi_wire_test.cc openpi_observation_test.cc
               LIBS seam_openpi_codec)

# The endpoint: per-connection SEAM state and the frames it sends (openpi_session,
# openpi_frames), and the Boost.Beast server (openpi_server) over PolicyService's in-process
# API. Boost.Beast and Boost.Asio are header-only in Boost 1.74; TLS is OpenSSL's.
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
add_library(seam_openpi openpi_session.cc openpi_frames.cc openpi_server.cc)
seam_target_defaults(seam_openpi)
target_link_libraries(seam_openpi PUBLIC seam_openpi_codec seam_policy_service seam_server_metrics
                      PRIVATE Boost::headers OpenSSL::SSL OpenSSL::Crypto spdlog::spdlog)
# GCC 12 at -O3 inlines Boost.Asio's scheduler (scheduler.ipp) into our handlers and then
# reports -Wnull-dereference inside it; the warning is in Asio's code, not ours, and comes
# through despite the system include. Only this file includes Asio.
set_source_files_properties(openpi_server.cc PROPERTIES COMPILE_OPTIONS "-Wno-null-dereference")
# Under the sanitizer builds, GCC 12's UBSan instrumentation of Asio's and Beast's handler
# templates takes this one file past 8 GB and 10 minutes (measured: ASan + UBSan at -O2 -g);
# with ASan alone it is 5.4 GB and 4 minutes. So it gets ASan only; every other file keeps
# both, and the connection code's logic is covered by the end-to-end tests.
if(SEAM_SANITIZE MATCHES "undefined")
  set_property(SOURCE openpi_server.cc APPEND PROPERTY COMPILE_OPTIONS "-fno-sanitize=undefined")
endif()
# Beast's string_view as std::string_view, so header values pass to our functions as they are.
target_compile_definitions(seam_openpi PRIVATE BOOST_BEAST_USE_STD_STRING_VIEW)

seam_add_gtest(seam_openpi_session_test SOURCES openpi_session_test.cc openpi_frames_test.cc LIBS seam_openpi)
