#!/usr/bin/env bash
# Installs what SEAM Server needs on Debian 12, from Debian's packages only.
# Idempotent: installs only what is missing, and runs apt-get update only then.
set -euo pipefail

packages=(
  g++ cmake ninja-build pkg-config git
  libtorch-dev python3-torch libopenblas0-pthread
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libspdlog-dev libeigen3-dev libcli11-dev nlohmann-json3-dev libssl-dev libsentencepiece-dev
  libturbojpeg0-dev libpng-dev
  libcpp-httplib-dev prometheus-cpp-dev libboost-dev libmsgpack-cxx-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  clang-14 libclang-rt-14-dev clang-format clang-tidy
  python3-numpy python3-pytest python3-matplotlib python3-grpcio python3-sentencepiece
  python3-msgpack python3-websocket python3-flake8
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "deps: all ${#packages[@]} Debian packages present"
  exit 0
fi

sudo=""
if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
echo "deps: installing ${missing[*]}"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "deps: done"
