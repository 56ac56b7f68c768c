# Train TASK into $RUNS/TASK/RUN with the fast preset for at most MINUTES of wall time, resuming the run
# if it has a checkpoint; the console goes to $RUNS/TASK/RUN.log (last lines printed).
#   bash scripts/device/train.sh TASK RUN MINUTES [train.py arguments ...]
# LAUNCH replaces `python` as the launcher, e.g. LAUNCH="python -m torch.distributed.run --standalone
# --nproc_per_node=1" (torchrun).
source scripts/device/setup.sh
task=$1; run=$2; minutes=$3; shift 3
resume=""; last_checkpoint "$task" "$run" >/dev/null && resume="--resume"
mkdir -p "$RUNS/$task"
${LAUNCH:-python} train.py --task "$task" --preset fast --run-name "$run" --log-root "$RUNS" $resume \
  --max-iterations 5000 --set "train.runner.max_minutes=$minutes" "$@" 2>&1 | quiet >> "$RUNS/$task/$run.log"
tail -n 4 "$RUNS/$task/$run.log"
