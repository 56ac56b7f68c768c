# Throughput: physics, env and training in one process at 8192 envs, then physics at 4096 and 16384.
source scripts/device/setup.sh
python -m legged_thermal.bench --mode all --device cuda --num-envs 8192 --steps 300 --iterations 6 \
  --profile --out "$OUT/bench_all_8192.json" 2>&1 | quiet | tail -4
for n in 4096 16384; do
  python -m legged_thermal.bench --mode physics --device cuda --num-envs $n --steps 300 \
    --out "$OUT/bench_physics_$n.json" 2>&1 | quiet | tail -1
done
