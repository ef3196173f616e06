// Sanitizer defaults baked into the fuzz targets, so running one by hand behaves as CI does:
// any undefined behaviour stops the run with a stack trace (UBSan only prints by default,
// and libFuzzer would never see it), and leaks are checked at exit.
extern "C" const char* __ubsan_default_options() { return "halt_on_error=1:print_stacktrace=1"; }
extern "C" const char* __asan_default_options() { return "detect_leaks=1"; }
