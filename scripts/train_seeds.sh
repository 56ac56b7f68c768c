#!/usr/bin/env bash
# Train runs of one task side by side on this host's GPU, then pack each run into an output folder.
#
#   bash scripts/train_seeds.sh [--out DIR] [--runs DIR] [--unpack-from DIR] [--minutes M]
#       [--init-from CKPT] [--launch CMD] TASK NAME[:SEED[:CONFIG]]... [-- TRAIN_ARGS...]
#
# Each run is NAME[:SEED[:CONFIG]]: the run folder RUNS/TASK/NAME (--runs, default logs), its --seed
# (default: the task's) and a TOML file layered over the task with --config (what differs between the
# runs). A run that has a checkpoint resumes; one whose folder is missing is first unpacked from
# TASK-NAME.tar.gz in the --unpack-from folder (default: the --out folder, where an earlier call packed
# it), so a run moved to another machine as its tarball continues there. A run with neither starts from
# CKPT (train.py --init-from: networks and optimiser states; a checkpoint file, or OTHER_TASK/NAME for the
# last checkpoint of that run under RUNS) or from random networks. M is each run's wall-time budget in
# this call (train.runner.max_minutes: the run stops after the iteration that passes it, with a
# checkpoint and an export). CMD replaces `python`, e.g. "torchrun --standalone --nproc_per_node=1".
# TRAIN_ARGS go to every run's train.py, e.g. --preset robust_finetune --max-iterations 5000.
#
# On a GPU the simulator's kernels are compiled once before the runs start (minutes on a fresh machine,
# seconds when cached: docs/TRAINING.md), so that runs side by side do not compile them at the same
# time. Each run's console goes to RUNS/TASK/NAME.log, and each run is packed into DIR/TASK-NAME.tar.gz
# (its folder with the last checkpoint only, and the log; default DIR logs/packed), failed or not. Exit
# status 1 if a run failed, 2 for bad arguments. Paths are relative to the project root. A copy of the
# tree without .git records its commit as "unknown" unless LEGGED_THERMAL_GIT_COMMIT is set
# (docs/TRAINING.md).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/runs.sh
usage="usage: bash scripts/train_seeds.sh [--out DIR] [--runs DIR] [--unpack-from DIR] [--minutes M] [--init-from CKPT] [--launch CMD] TASK NAME[:SEED[:CONFIG]]... [-- TRAIN_ARGS...]"
bad() { echo "train_seeds.sh: $1" >&2; echo "$usage" >&2; exit 2; }

out=logs/packed runs_dir=logs unpack_from="" minutes="" init="" launch=python
while [ $# -gt 0 ]; do
  case $1 in
    --out) [ $# -ge 2 ] || bad "--out needs a folder"; out=$2; shift 2 ;;
    --runs) [ $# -ge 2 ] || bad "--runs needs a folder"; runs_dir=$2; shift 2 ;;
    --unpack-from) [ $# -ge 2 ] || bad "--unpack-from needs a folder"; unpack_from=$2; shift 2 ;;
    --minutes) [ $# -ge 2 ] || bad "--minutes needs a value"; minutes=$2; shift 2 ;;
    --init-from) [ $# -ge 2 ] || bad "--init-from needs a checkpoint"; init=$2; shift 2 ;;
    --launch) [ $# -ge 2 ] || bad "--launch needs a command"; launch=$2; shift 2 ;;
    -h|--help) echo "$usage"; exit 0 ;;
    -*) bad "unknown option '$1'" ;;
    *) break ;;
  esac
done
[ $# -ge 2 ] || bad "expected a task and at least one run"
task=$1; shift
[ -f "envs/tasks/$task.toml" ] || bad "unknown task '$task': expected one of $(cd envs/tasks && ls -- *.toml | sed 's/\.toml$//' | paste -sd' ')"
runs=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do runs+=("$1"); shift; done
[ $# -gt 0 ] && shift  # the "--"
train_args=("$@")
[ ${#runs[@]} -gt 0 ] || bad "expected at least one run"
[ -z "$minutes" ] || [[ $minutes =~ ^[0-9]+([.][0-9]+)?$ ]] || bad "--minutes must be a number of minutes, got '$minutes'"
[ -z "$unpack_from" ] || [ -d "$unpack_from" ] || bad "--unpack-from '$unpack_from': no such folder"
names=()
for spec in "${runs[@]}"; do
  IFS=: read -r name seed config <<< "$spec"
  [[ $name =~ ^[A-Za-z0-9_.]+$ ]] || bad "run name '$name' of '$spec': expected letters, digits, '_' and '.'"
  [ -z "$seed" ] || [[ $seed =~ ^[0-9]+$ ]] || bad "seed '$seed' of '$spec': expected a non-negative integer"
  [ -z "$config" ] || [ -f "$config" ] || bad "config '$config' of '$spec': no such file in the tree"
  names+=("$name")
done
[ "$(printf '%s\n' "${names[@]}" | sort | uniq -d)" = "" ] || bad "run names repeat: ${names[*]}"

mkdir -p "$runs_dir/$task" "$out"
lock="$runs_dir/.train_seeds.lock"
# One script at a time (flock) while it unpacks and compiles: several may run side by side, e.g. one per task.
(flock 9 && unpack_runs "${unpack_from:-$out}" "$runs_dir" missing) 9>"$lock"
# The init checkpoint may be one of the runs just unpacked, so it is looked up only now.
if [ -n "$init" ] && [ ! -f "$init" ]; then
  IFS=/ read -r init_task init_name <<< "$init"
  found=$(last_checkpoint "$runs_dir" "$init_task" "${init_name:-}") || bad "--init-from '$init': neither a checkpoint file nor a run with one under $runs_dir"
  init=$found
fi
read -r -a launcher <<< "$launch"
if python -c "import sys, torch; sys.exit(not torch.cuda.is_available())" 2>/dev/null; then
  (
    flock 9
    python -m legged_thermal.bench --mode env --device cuda --num-envs 64 --steps 5 2>&1 | quiet | tail -1 | cut -c1-200
  ) 9>"$lock"
fi

pids=()
for spec in "${runs[@]}"; do
  IFS=: read -r name seed config <<< "$spec"
  args=(--task "$task" --run-name "$name" --log-root "$runs_dir")
  [ -z "$seed" ] || args+=(--seed "$seed")
  [ -z "$config" ] || args+=(--config "$config")
  [ -z "$minutes" ] || args+=(--set "train.runner.max_minutes=$minutes")
  if last_checkpoint "$runs_dir" "$task" "$name" >/dev/null; then
    args+=(--resume)
  elif [ -n "$init" ]; then
    args+=(--init-from "$init")
  fi
  echo "$task/$name: ${launcher[*]} train.py ${args[*]} ${train_args[*]}"
  ("${launcher[@]}" train.py "${args[@]}" "${train_args[@]}" 2>&1 | quiet >> "$runs_dir/$task/$name.log") &
  pids+=($!)
done

failed=0
for i in "${!pids[@]}"; do
  if ! wait "${pids[$i]}"; then
    echo "$task/${names[$i]}: train.py failed"
    failed=1
  fi
done
for name in "${names[@]}"; do
  pack_run "$runs_dir" "$task" "$name" "$out"
  echo "== $task/$name"
  tail -n 4 "$runs_dir/$task/$name.log"
done
exit $failed
