# A robot-side program that uses only the installed seam_client package.
cmake_minimum_required(VERSION 3.22)
project(seam_client_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(seam_client 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE seam::seam_client)
