#!/usr/bin/env python3
"""Checks the layering the folders promise, by their #include lines (docs/design.md, "Layering").

Every target sees the repository root as an include directory (CMake's seam_target_defaults),
so the compiler would accept "server/runtime/model_bundle.h" from the gRPC service; this check
is what refuses it. Each rule names a folder, what its files must not include (path
prefixes, matched against the text between the quotes or angle brackets) and the few headers
it may include from a forbidden folder, with the reason.

    scripts/check_layering.py [ROOT]     check the tree at ROOT (default: this checkout)
    scripts/check_layering.py --self-test

Exit status 0 when clean; 1 with one line per violation: the file, its line, the include and
the rule it breaks. Standard library only.
"""
import os
import re
import sys
import tempfile

TORCH = ("torch/", "ATen/", "c10/", "caffe2/")
GRPC = ("grpc/", "grpcpp/", "grpc++/", "google/protobuf/")
PROTO = ("proto/", "seam/v1/")  # the repository's proto/ and the code generated from it
# server/runtime's torch-free headers (the seam_manifest library): the manifest of a bundle.
# The runtime headers that need no LibTorch: the manifest, checksums and the load options.
MANIFEST = ("server/runtime/bundle_manifest.h", "server/runtime/file_checksum.h", "server/runtime/bundle_load_options.h")
# The engine's torch-free options, which the service's ServerOptions holds.
ENGINE_OPTIONS = ("server/engine/engine_options.h",)
# The engine boundary the service defines and server/engine implements (seam_engine_api).
ENGINE_API = ("server/service/policy_engine.h", "server/service/inference_request.h")
SOURCE_SUFFIXES = (".h", ".hpp", ".cc", ".cpp", ".cu", ".inl")
INCLUDE = re.compile(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]')


class Rule:
    def __init__(self, folder, promise, forbid, allow=(), allow_in=None, tests_may=()):
        self.folder = folder.rstrip("/") + "/"
        self.promise = promise
        self.forbid = tuple(forbid)
        self.allow = tuple(allow)
        self.allow_in = allow_in or {}  # file -> headers only that file may include
        self.tests_may = tuple(tests_may)  # prefixes allowed in *_test.cc files only

    def violation(self, path, header):
        if not header.startswith(self.forbid):
            return False
        if header in self.allow or header in self.allow_in.get(path, ()):
            return False
        if header.startswith(self.tests_may) and re.search(r"_test\.(cc|cpp)$", path):
            return False
        return True


RULES = [
    Rule("common", "common/ is shared by server and client and depends on nothing of theirs",
         TORCH + GRPC + PROTO + ("server/", "client/", "tools/", "tests/")),
    Rule("proto", "proto/ is the wire contract: gRPC and common/ only",
         TORCH + ("server/", "client/", "tools/")),
    Rule("server/guidance", "guidance is pure C++ on float spans: no LibTorch, runtime, service, engine or gRPC",
         TORCH + GRPC + PROTO + ("server/runtime/", "server/service/", "server/engine/")),
    Rule("server/runtime", "the runtime knows no gRPC, proto, service or engine",
         GRPC + PROTO + ("server/service/", "server/engine/")),
    Rule("server/engine", "the engine (LibTorch) knows no gRPC or proto, and of the service only its engine interface",
         GRPC + PROTO + ("server/service/",), allow=ENGINE_API),
    Rule("server/service", "the service (gRPC) links no LibTorch: no torch headers, runtime or engine",
         TORCH + ("server/runtime/", "server/engine/"), allow=MANIFEST + ENGINE_OPTIONS,
         # seam-server's main.cc is the composition root: it hands the engine to the service.
         allow_in={"server/service/main.cc": ("server/engine/engine_loader.h", "server/runtime/thread_config.h",
                                              "server/runtime/cpu_settings.h")}),
    Rule("server/openpi", "the openpi endpoint (Boost.Beast, msgpack) calls the service's in-process API: "
         "no LibTorch, runtime or engine",
         TORCH + ("server/runtime/", "server/engine/"), allow=MANIFEST),
] + [
    Rule(folder, folder + " has no LibTorch and no gRPC",
         TORCH + GRPC + PROTO + ("server/runtime/", "server/service/", "server/engine/"), allow=MANIFEST)
    for folder in ("server/preprocess", "server/scheduler", "server/sessions", "server/metrics")
] + [
    Rule("server/repository", "the model repository holds engines through their torch-free interface only: "
         "no LibTorch, gRPC, runtime or engine",
         TORCH + GRPC + PROTO + ("server/runtime/", "server/service/", "server/engine/"),
         allow=MANIFEST + ENGINE_API + ENGINE_OPTIONS),
] + [
    Rule("client", "client/ is what a robot installs: nothing from server/ or tools/ (common/ and proto/ only)",
         TORCH + ("server/", "tools/", "tests/"), tests_may=("tests/testing/",)),
    Rule("server", "the product never includes the lab: nothing of server/ includes tools/ (the simulator, "
         "seam-eval, seam-bench, the smoothness metrics)", ("tools/",)),
]


def includes(path):
    with open(path, encoding="utf-8", errors="replace") as f:
        for number, line in enumerate(f, 1):
            m = INCLUDE.match(line)
            if m:
                yield number, m.group(1)


def check(root):
    """Returns the violations under root as printable lines."""
    problems = []
    for rule in RULES:
        top = os.path.join(root, rule.folder)
        if not os.path.isdir(top):
            continue
        for directory, dirs, files in os.walk(top):
            dirs.sort()
            for name in sorted(files):
                if not name.endswith(SOURCE_SUFFIXES):
                    continue
                full = os.path.join(directory, name)
                path = os.path.relpath(full, root).replace(os.sep, "/")
                for number, header in includes(full):
                    if rule.violation(path, header):
                        problems.append(f'{path}:{number}: includes "{header}": {rule.promise}')
    return problems


def self_test():
    """A tree with one violation per kind must fail, naming each file and include; a clean one passes."""
    cases = {
        "common/a.h": "#include \"server/runtime/model_bundle.h\"\n",
        "server/guidance/b.cc": "#include <torch/torch.h>\n",
        "server/runtime/c.cc": "#include <grpcpp/grpcpp.h>\n",
        "server/service/d.cc": "#include \"server/runtime/euler_sampler.h\"\n",
        "server/service/e.cc": "  #  include <ATen/ATen.h>\n",
        "server/engine/f.cc": "#include \"server/service/policy_service.h\"\n",
        "client/g/h.cc": "#include \"server/service/seam_server.h\"\n",
        "client/g/i.cc": "#include \"tests/testing/command_runner.h\"\n",
        "server/metrics/j.cc": "#include \"tools/metrics/smoothness_metrics.h\"\n",
    }
    clean = {
        "server/service/ok.cc": "#include \"server/runtime/bundle_manifest.h\"\n#include <grpcpp/grpcpp.h>\n",
        "server/service/main.cc": "#include \"server/engine/engine_loader.h\"\n",
        "server/engine/ok.cc": "#include \"server/service/policy_engine.h\"\n#include <torch/torch.h>\n",
        "client/g/ok_test.cc": "#include \"tests/testing/command_runner.h\"\n#include \"common/status.h\"\n",
        "tools/anything.cc": "#include \"server/runtime/model_bundle.h\"\n",
    }
    with tempfile.TemporaryDirectory() as root:
        for files in (cases, clean):
            for path, text in files.items():
                os.makedirs(os.path.dirname(os.path.join(root, path)), exist_ok=True)
                with open(os.path.join(root, path), "w") as f:
                    f.write("// a file\n" + text)
        problems = check(root)
        failures = []
        for path, text in cases.items():
            header = INCLUDE.match(text).group(1)
            if not any(p.startswith(f'{path}:2: includes "{header}"') for p in problems):
                failures.append(f"self-test: no violation reported for {path} including {header}")
        for path in clean:
            failures += [f"self-test: false positive: {p}" for p in problems if p.startswith(path + ":")]
    for line in failures:
        print(line, file=sys.stderr)
    if not failures:
        print(f"check_layering: self-test OK ({len(cases)} violations found, {len(clean)} clean files passed)")
    return 1 if failures else 0


def main(argv):
    if argv[1:] == ["--self-test"]:
        return self_test()
    if len(argv) > 2 or (len(argv) == 2 and argv[1].startswith("-")):
        print(__doc__, file=sys.stderr)
        return 2
    root = argv[1] if len(argv) == 2 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    problems = check(root)
    for line in problems:
        print(line, file=sys.stderr)
    if problems:
        print(f"check_layering: {len(problems)} include(s) break the layering (docs/design.md, Layering)",
              file=sys.stderr)
        return 1
    print(f"check_layering: OK ({len(RULES)} rules)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
