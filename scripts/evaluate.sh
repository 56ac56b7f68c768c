#!/usr/bin/env bash
# The paper's evaluation on the CPU (plain MuJoCo backend): 30-minute endurance runs of the shipped
# policies, the torque headroom of each (how much lower its torques would have to be to stay under T_max
# for 30 min), short full-rate recordings for the gait analysis, and the figures in docs/figures/.
#   bash scripts/evaluate.sh [POLICY_NAME ...]     (default: a1_baseline a1_thermal)
set -euo pipefail
cd "$(dirname "$0")/.."
names=("${@:-a1_baseline a1_thermal}")
data=logs/eval; mkdir -p "$data" docs/results
for name in ${names[@]}; do
  policy=resources/policies/$name/policy.pt
  python -m legged_thermal.eval.endurance --policy "$policy" --minutes 30 --num-envs 16 --device cpu \
    --mcap "$data/$name-endurance.mcap" --mcap-every 25 --json | tail -1 > "docs/results/$name-endurance.json"
  python -m legged_thermal.eval.headroom "docs/results/$name-endurance.json" --json | tail -1 \
    > "docs/results/$name-headroom.json"
  python -m legged_thermal.eval.endurance --policy "$policy" --minutes 2 --vx 1.2 --num-envs 16 --device cpu \
    --json | tail -1 > "docs/results/$name-cold-1.2.json"
  python play.py --policy "$policy" --seconds 20 --device cpu --backend mujoco --mcap "$data/$name-gait.mcap"
done
