#!/usr/bin/env bash
# Throughput of physics, env and training on this host's GPU, one process per env count, with the profile:
#
#   bash scripts/bench.sh [--out DIR] [--device DEVICE] [NUM_ENVS ...]
#
# writes DIR/bench_all_NUM_ENVS.json (default DIR logs/bench, DEVICE cuda, NUM_ENVS 8192 4096 16384);
# about a minute per size on a warm machine (docs/BENCHMARKS.md). Paths are relative to the project root.
# Exit status 2 for bad arguments, else that of the last failed benchmark (1 when its graph check fails).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/runs.sh
usage="usage: bash scripts/bench.sh [--out DIR] [--device DEVICE] [NUM_ENVS ...]"
bad() { echo "bench.sh: $1" >&2; echo "$usage" >&2; exit 2; }

out=logs/bench device=cuda
while [ $# -gt 0 ]; do
  case $1 in
    --out) [ $# -ge 2 ] || bad "--out needs a folder"; out=$2; shift 2 ;;
    --device) [ $# -ge 2 ] || bad "--device needs a device"; device=$2; shift 2 ;;
    -h|--help) echo "$usage"; exit 0 ;;
    -*) bad "unknown option '$1'" ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || set -- 8192 4096 16384
for n in "$@"; do
  [[ $n =~ ^[1-9][0-9]*$ ]] || bad "NUM_ENVS must be a positive integer, got '$n'"
done
mkdir -p "$out"
status=0
for n in "$@"; do
  python -m legged_thermal.bench --mode all --device "$device" --num-envs "$n" --steps 300 --iterations 6 \
    --profile --out "$out/bench_all_$n.json" 2>&1 | quiet | tail -1 | cut -c1-1500 || status=$?
done
exit $status
