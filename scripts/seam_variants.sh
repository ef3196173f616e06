#!/usr/bin/env bash
# SEAM's settings frontier on both geometries: every setting below, closed loop through
# seam-server, on development seeds (for the choice of the recommended setting) and on the
# reported seeds, then the report (scripts/seam_variants_report.py).
#
#   scripts/seam_variants.sh [--dev-episodes 30] [--episodes 50] [--out DIR] [--only dev|report]
#
# Bundles: H30 = model_export/bundles/bifurcation (the served policy), H50 =
# model_export/bundles/bifurcation-h50
# (override with SEAM_H30_BUNDLE / SEAM_H50_BUNDLE). Seeds: development runs use seam-eval
# --seed 7001, reported runs the default seed 0, so the choice never sees a reported episode.
# Each run is skipped when its JSON exists, so an interrupted sweep resumes where it stopped.
# Results: DIR (default tools/results/seam_variants): {dev,report}_{h30,h50}.json.gz, and
# seam_variants.{json,md,png}. About 45 settings x 500 episodes per run; on the 2-core machine
# each reported run takes about 10 minutes.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="$root/tools/results/seam_variants"
dev_episodes=30
episodes=50
only=""
while [ $# -gt 0 ]; do
  case "$1" in
    --dev-episodes) dev_episodes="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    -h|--help) sed -n '2,15p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "seam_variants.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
done
h30="${SEAM_H30_BUNDLE:-$root/model_export/bundles/bifurcation}"
h50="${SEAM_H50_BUNDLE:-$root/model_export/bundles/bifurcation-h50}"

# The settings. seam-paper rows fill what they leave out from the paper's setting (λ 0.1,
# M 20, flat rows, linear schedule, no gate), whatever the server's defaults are.
settings=(
  baseline
  seam-paper                                         # the paper's: all of rows 1..M
  seam-paper:window=2                                # rows: the join only
  seam-paper:window=4
  seam-paper:window=10                               # rows: the executed rows 1..K
  seam-paper:start=10                                # rows: the unexecuted overlap K+1..M
  seam-paper:lambda=0.05
  seam-paper:lambda=0.2,window=4
)
for tau in 1 2 3 5; do
  for lam in 0.2 0.3 0.5; do settings+=("seam-paper:profile=exp,taper=$tau,lambda=$lam"); done
done
for profile in linear cosine; do
  for tau in 4 8; do
    for lam in 0.3 0.5; do settings+=("seam-paper:profile=$profile,taper=$tau,lambda=$lam"); done
  done
done
for gate in 0.1 0.2 0.3 0.5; do settings+=("seam-paper:profile=exp,taper=2,lambda=0.3,gate=$gate"); done
settings+=(
  seam-paper:profile=exp,taper=3,lambda=0.3,gate=0.2
  seam-paper:profile=exp,taper=3,lambda=0.3,gate=0.3
  seam-paper:profile=exp,taper=3,lambda=0.3,gate=0.4
  seam-paper:profile=exp,taper=3,lambda=0.5,gate=0.3
  seam-paper:profile=exp,taper=5,lambda=0.3,gate=0.3
  seam-paper:profile=cosine,taper=8,lambda=0.3,gate=0.3
  seam-paper:gate=0.3
  seam-paper:lambda=0.2,gate=0.3
  seam-paper:profile=exp,taper=2,lambda=0.3,schedule=late,late=3
  seam-paper:profile=exp,taper=2,lambda=0.3,schedule=late,late=5
  seam-paper:profile=exp,taper=2,lambda=0.5,schedule=quadratic
  seam-paper:schedule=late,late=3
)
methods="$(IFS=,; echo "${settings[*]}")"

mkdir -p "$out"
run() {  # run NAME BUNDLE SEED EPISODES
  local name="$1" bundle="$2" seed="$3" per_task="$4"
  if [ -f "$out/$name.json.gz" ]; then
    echo "== $name: kept ($out/$name.json.gz)"
    return
  fi
  echo "== $name: ${#settings[@]} settings x $per_task episodes per task, seed $seed, bundle $bundle"
  "$root/scripts/eval.sh" --bundle "$bundle" --out "$out/work-$name" -- \
    --methods "$methods" --episodes-per-task "$per_task" --seed "$seed" --trajectories none
  gzip -9 -c "$out/work-$name/eval.json" >"$out/$name.json.gz"
  rm -rf "$out/work-$name"
}
if [ "$only" != "report" ]; then
  run dev_h30 "$h30" 7001 "$dev_episodes"
  run dev_h50 "$h50" 7001 "$dev_episodes"
fi
if [ "$only" != "dev" ]; then
  run report_h30 "$h30" 0 "$episodes"
  run report_h50 "$h50" 0 "$episodes"
fi
args=()
for g in h30 h50; do
  [ -f "$out/report_$g.json.gz" ] && args+=(--run "${g^^}=$out/report_$g.json.gz")
  [ -f "$out/dev_$g.json.gz" ] && args+=(--dev-run "${g^^}=$out/dev_$g.json.gz")
done
if [ ${#args[@]} -gt 0 ]; then
  /usr/bin/python3 "$root/scripts/seam_variants_report.py" "${args[@]}" --json "$out/seam_variants.json" \
    --markdown "$out/seam_variants.md" --plot "$out/seam_variants.png" >/dev/null
  echo "== report: $out/seam_variants.md"
fi
