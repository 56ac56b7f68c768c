# Throughput: physics, env and training in one process (with the profile) at 4096, 8192 and 16384 envs;
# about a minute per size on a warm machine (H200, 2026-12-14).
source scripts/device/setup.sh
for n in 8192 4096 16384; do
  python -m legged_thermal.bench --mode all --device cuda --num-envs $n --steps 300 --iterations 6 \
    --profile --out "$OUT/bench_all_$n.json" 2>&1 | quiet | tail -1 | cut -c1-1500
done
