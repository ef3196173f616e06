# server/: one library per concern. Dependencies point inward:
#   common  <- runtime <- guidance (guidance uses runtime's types only through headers)
add_subdirectory(common)
add_subdirectory(guidance)
add_subdirectory(runtime)
