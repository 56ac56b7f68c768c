#!/usr/bin/env bash
# Throughput of physics, env and training, one process per size, with the profile (device machine):
#   bash scripts/device/bench.sh [NUM_ENVS ...]        (default 8192 4096 16384)
# writes $OUT/bench_all_NUM_ENVS.json; about a minute per size on a warm machine (H200, 2026-12-14).
set -euo pipefail
cd "$(dirname "$0")/../.."
[ $# -gt 0 ] || set -- 8192 4096 16384
for n in "$@"; do
  [[ $n =~ ^[1-9][0-9]*$ ]] || { echo "bench.sh: NUM_ENVS must be a positive integer, got '$n'" >&2; exit 2; }
done
source scripts/device/setup.sh
for n in "$@"; do
  python -m legged_thermal.bench --mode all --device cuda --num-envs "$n" --steps 300 --iterations 6 \
    --profile --out "$OUT/bench_all_$n.json" 2>&1 | quiet | tail -1 | cut -c1-1500
done
