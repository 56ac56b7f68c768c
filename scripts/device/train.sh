# Train TASK with the fast preset for at most MINUTES of wall time (resumes the run if it exists), then
# copy the export, the last checkpoint and the logs to $OUT.
#   bash scripts/device/train.sh TASK MINUTES [--set KEY=VALUE ...]
source scripts/device/setup.sh
task=$1; minutes=$2; shift 2
run="$RUNS/$task/fast"
resume=""; ls "$run"/model_*.pt >/dev/null 2>&1 && resume="--resume"
python train.py --task "$task" --preset fast --run-name fast --log-root "$RUNS" $resume \
  --set "train.runner.max_minutes=$minutes" "$@" 2>&1 | quiet | tail -n 60
mkdir -p "$OUT/$task"
cp "$run"/exported/policy.* "$run"/config.toml "$run"/run_info.json "$OUT/$task/" 2>/dev/null
cp "$(ls -v "$run"/model_*.pt | tail -1)" "$OUT/$task/"
cp "$run"/train*.mcap "$OUT/$task/" 2>/dev/null
ls -la "$OUT/$task"
