#!/usr/bin/env bash
# The sanitizer stage of CI (docs/testing.md "Sanitizers", "Fuzzing"): three instrumented trees,
# each built with only the targets its tests need, then run. Exits non-zero on any failure.
#   asan  (build-asan, gcc, ASan + UBSan): the C++ unit and integration tests, seam-server
#         included; the Python and package tests and XX#         client/tools/) are left out.
#   tsan  (build-tsan, gcc, TSan): the scheduler, session store, metrics and model manager
#         tests, which run those classes from many threads at once (requests racing loads,
#         unloads and reloads of model versions included).
#   fuzz  (build-fuzz, clang-14, libFuzzer + ASan + UBSan): replays the seed corpora, then
#         fuzzes each target for SEAM_FUZZ_SECONDS (default 30) with leak detection on.
# Usage: scripts/test_sanitizers.sh [asan] [tsan] [fuzz]   (default: all three, in that order)
# Environment: SEAM_JOBS (build jobs, default nproc), SEAM_FUZZ_SECONDS, SEAM_ASAN_DIR,
# SEAM_TSAN_DIR, SEAM_FUZZ_DIR (build directories, defaults build-asan, build-tsan, build-fuzz).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
jobs="${SEAM_JOBS:-$(nproc)}"
fuzz_seconds="${SEAM_FUZZ_SECONDS:-30}"
asan_dir="${SEAM_ASAN_DIR:-$root/build-asan}"
tsan_dir="${SEAM_TSAN_DIR:-$root/build-tsan}"
fuzz_dir="${SEAM_FUZZ_DIR:-$root/build-fuzz}"
stages=("$@")
if [ ${#stages[@]} -eq 0 ]; then stages=(asan tsan fuzz); fi

"$root/scripts/deps.sh"
source "$root/scripts/threads.sh"
generator=()
if command -v ninja >/dev/null 2>&1; then generator=(-G Ninja); fi

# Every test binary under ASan except the tools' (seam-bench, -demo and -eval in tools/,
# seam-cli in client/seam_cli/: the slowest to compile, and they drive the same server code
# the service tests do).
asan_targets=(
  seam_common_test seam_guidance_test seam_runtime_test seam_scheduler_test seam_sessions_test
  seam_preprocess_test seam_sentencepiece_test seam_server_metrics_test seam_metrics_test
  seam_request_validator_test seam_grpc_status_test seam_client_test
  seam_integration_test prompt_parity_test seam_service_test seam_replica_failover_test seam-server
  seam_openpi_codec_test seam_openpi_session_test seam_repository_test seam_model_manager_test
)
# Torch- and gRPC-free binaries, rerun with leak detection on (see the asan stage).
asan_leak_checked=(
  common/seam_common_test server/scheduler/seam_scheduler_test
  server/sessions/seam_sessions_test server/preprocess/seam_preprocess_test
  server/metrics/seam_server_metrics_test tools/metrics/seam_metrics_test
  server/repository/seam_repository_test server/repository/seam_model_manager_test
)
tsan_targets=(seam_scheduler_test seam_sessions_test seam_server_metrics_test seam_model_manager_test)
fuzz_targets=(fuzz_infer_request fuzz_image_decoder)
# Not run here: Python tests (uninstrumented interpreters; every seam_add_pytest entry is
# labelled `python`, whatever its name) and the package test (it rebuilds the client with
# another compiler invocation). Tests of binaries not built in a
# tree are left out by unbuilt_tests below.
not_sanitized='python|package'
not_sanitized_label='^python$'

# unbuilt_tests <dir>: a CTest regex matching the tests whose program was not built there
# (gtest_discover_tests' <target>_NOT_BUILT placeholders, add_test()s of other tools).
unbuilt_tests() {
  ctest --test-dir "$1" --show-only=json-v1 | /usr/bin/python3 -c '
import json, os, re, sys
names = [t["name"] for t in json.load(sys.stdin)["tests"]
         if not os.path.exists((t.get("command") or [""])[0])]
print("|".join("^" + re.sub(r"([][.*+?^$()|\\])", r"\\\1", n) + "$" for n in names) or "^$")'
}

# configure <dir> <cmake args...>: a fresh or existing tree, (re)configured like build.sh.
configure() {
  local dir="$1"; shift
  mkdir -p "$dir"
  cmake -S "$root" -B "$dir" "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >"$dir/configure.log" 2>&1 \
    || { cat "$dir/configure.log"; return 1; }
}

stage_asan() {
  configure "$asan_dir" -DSEAM_SANITIZE=address,undefined || return 1
  cmake --build "$asan_dir" -j "$jobs" --target "${asan_targets[@]}" || return 1
  local status=0
  # Leak checking off for the suite: LibTorch's and gRPC's process-lifetime allocations
  # (kernel registries, completion queues) are reported as leaks at exit.
  ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
    ctest --test-dir "$asan_dir" --output-on-failure -j "$jobs" --timeout 900 \
    -LE "$not_sanitized_label" -E "$not_sanitized|$(unbuilt_tests "$asan_dir")" || status=1
  local test
  for test in "${asan_leak_checked[@]}"; do
    echo "== asan: $test with leak detection"
    ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
      "$asan_dir/$test" --gtest_brief=1 || status=1
  done
  return $status
}

stage_tsan() {
  configure "$tsan_dir" -DSEAM_SANITIZE=thread || return 1
  cmake --build "$tsan_dir" -j "$jobs" --target "${tsan_targets[@]}" || return 1
  # halt_on_error: a race fails its test instead of scrolling past in the log. No test
  # here needs the exported bundles, so their fixture is not run.
  TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1" \
    ctest --test-dir "$tsan_dir" --output-on-failure -j "$jobs" --timeout 900 \
    -LE "$not_sanitized_label" -E "$not_sanitized|^export_test_bundles\$|$(unbuilt_tests "$tsan_dir")"
}

stage_fuzz() {
  configure "$fuzz_dir" -DCMAKE_CXX_COMPILER=clang++-14 -DSEAM_FUZZ=ON \
    -DSEAM_SANITIZE=fuzzer-no-link,address,undefined || return 1
  cmake --build "$fuzz_dir" -j "$jobs" --target "${fuzz_targets[@]}" || return 1
  ctest --test-dir "$fuzz_dir" --output-on-failure -R '_seeds$' || return 1
  local target work status=0
  for target in "${fuzz_targets[@]}"; do
    # New inputs go to a scratch corpus; the generated seeds stay as they are.
    work="$fuzz_dir/tests/fuzz/work/$target"
    mkdir -p "$work"
    echo "== fuzz: $target for ${fuzz_seconds} s"
    # From its own folder, where a failing run leaves its crash (and the decoder target the
    # input before it).
    (cd "$fuzz_dir/tests/fuzz" && "./$target" -max_total_time="$fuzz_seconds" -detect_leaks=1 \
      -print_final_stats=1 -artifact_prefix="$target-" "$work" "corpus/$target" 2>"$target.log") \
      || { tail -n 60 "$fuzz_dir/tests/fuzz/$target.log"; status=1; }
    grep -E '^(stat::|Done)' "$fuzz_dir/tests/fuzz/$target.log" || true
  done
  return $status
}

overall=0
for stage in "${stages[@]}"; do
  case "$stage" in asan|tsan|fuzz) ;; *) echo "test_sanitizers.sh: unknown stage '$stage'" >&2; exit 2 ;; esac
  echo "== sanitizers: $stage"
  start=$SECONDS
  result=passed
  "stage_$stage" || { result=FAILED; overall=1; }
  echo "== sanitizers: $stage $result in $((SECONDS - start)) s"
done
if [ $overall -ne 0 ]; then echo "SANITIZER TESTS FAILED"; else echo "ALL SANITIZER TESTS PASSED"; fi
exit $overall
