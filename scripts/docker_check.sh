#!/usr/bin/env bash
# Builds the CPU image (docker/Dockerfile) and runs it for real: waits for its HEALTHCHECK to
# report healthy, sends one `seam-cli infer`, then stops it. Not part of CI (it takes long);
# its timings go to docs/deployment.md.
#
#   scripts/docker_check.sh            (as root on Debian 12; installs what is missing)
#   scripts/docker_check.sh --no-build (run the image already tagged, e.g. after a fix to
#                                       this script)
#
# With no registry reachable, the base image is made from Debian's own packages:
# debootstrap --variant=minbase bookworm, imported as debian:bookworm-slim. dockerd runs
# without a bridge network, so builds and containers use --network host (loopback only).
# Environment: SEAM_DOCKER_TAG (default seam-server:cpu), SEAM_DOCKER_ROOTFS (default
# /var/tmp/seam-bookworm-rootfs), SEAM_DOCKER_BUILD_FLAGS (extra `docker build` flags, e.g.
# --cpuset-cpus 1 to leave a core to other work).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
tag="${SEAM_DOCKER_TAG:-seam-server:cpu}"
rootfs="${SEAM_DOCKER_ROOTFS:-/var/tmp/seam-bookworm-rootfs}"
build=1
if [ "${1:-}" = "--no-build" ]; then build=0; shift; fi
t0=$SECONDS
stamp() { echo "== docker_check: $1 ($((SECONDS - t0)) s)"; }

missing=()
for p in docker.io debootstrap; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
if ! docker info >/dev/null 2>&1; then
  dockerd --bridge=none --iptables=false >/var/log/seam-dockerd.log 2>&1 &
  for _ in $(seq 1 60); do docker info >/dev/null 2>&1 && break; sleep 1; done
  docker info >/dev/null 2>&1 || { echo "docker_check: dockerd did not start (see /var/log/seam-dockerd.log)" >&2; exit 1; }
fi
stamp "docker engine up"

if ! docker image inspect debian:bookworm-slim >/dev/null 2>&1; then
  if [ ! -x "$rootfs/bin/sh" ]; then
    debootstrap --variant=minbase bookworm "$rootfs" http://deb.debian.org/debian >/dev/null
  fi
  tar -C "$rootfs" -c . | docker import - debian:bookworm-slim >/dev/null
fi
stamp "base image debian:bookworm-slim ready"

if [ $build -eq 1 ]; then
  # shellcheck disable=SC2086 # the flags are words on purpose
  docker build --network host ${SEAM_DOCKER_BUILD_FLAGS:-} -f "$root/docker/Dockerfile" -t "$tag" "$root"
fi
stamp "image $tag built ($(docker image inspect -f '{{.Size}}' "$tag" | awk '{printf "%.2f GB", $1 / 1e9}'))"

port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
metrics="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
name="seam-docker-check-$$"
# --network host: the container's ports are the host's loopback ports; the health check and
# the client use the same address.
docker run -d --rm --name "$name" --network host --entrypoint seam-server \
  --health-cmd "seam-cli health --target 127.0.0.1:$port" --health-interval 5s --health-start-period 120s \
  "$tag" --listen "127.0.0.1:$port" --metrics "127.0.0.1:$metrics" --model /opt/seam/models/pi05-small >/dev/null
trap 'docker stop "$name" >/dev/null 2>&1 || true' EXIT
for _ in $(seq 1 120); do
  state="$(docker inspect -f '{{.State.Health.Status}}' "$name" 2>/dev/null || echo gone)"
  [ "$state" = "healthy" ] && break
  [ "$state" = "gone" ] && { echo "docker_check: the container exited" >&2; exit 1; }
  sleep 2
done
[ "$state" = "healthy" ] || { echo "docker_check: not healthy after 240 s" >&2; docker logs "$name" | tail -20 >&2; exit 1; }
stamp "container healthy on 127.0.0.1:$port"
# pi05-small takes an 8-value state; cameras left out are masked.
# Captured, then cut: piping into head would end the exec with SIGPIPE under pipefail.
answer="$(docker exec "$name" sh -c 'printf "%s" "{\"prompt\": \"pick up the cube\", \"state\": [0, 0, 0, 0, 0, 0, 0, 0]}" \
  > /tmp/obs.json && seam-cli infer --target 127.0.0.1:'"$port"' --observation /tmp/obs.json --method seam --seed 1')"
printf '%s\n' "${answer:0:300}"
case "$answer" in
  *'"actions"'*) ;;
  *) echo "docker_check: seam-cli infer printed no actions" >&2; exit 1 ;;
esac
stamp "seam-cli infer answered"
