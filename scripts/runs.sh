#!/usr/bin/env bash
# Helpers for run folders, sourced by train_seeds.sh, pack_runs.sh and unpack_runs.sh (not run alone).
# A run of task TASK named NAME lives in RUNS/TASK/NAME (train.py --log-root RUNS --run-name NAME), its
# console in RUNS/TASK/NAME.log; packed, it is TASK-NAME.tar.gz (task names have no "-").

# stdin to stdout without Warp's and MuJoCo-Warp's kernel-cache lines.
quiet() { grep -v -E '^Module |^Warp |^   |took [0-9.]+ ms|Storing git diff' || true; }

# The newest checkpoint of run RUNS TASK NAME (no output and status 1 when it has none).
last_checkpoint() { ls -v "$1/$2/$3"/model_*.pt 2>/dev/null | tail -1 | grep .; }

# OUT/TASK-NAME.tar.gz from RUNS TASK NAME: the run folder with its last checkpoint only, and its console.
pack_run() {
  local runs=$1 task=$2 name=$3 out=$4 last members=()
  local tarball="$out/$task-$name.tar"
  [ -d "$runs/$task/$name" ] && members+=("$name")
  [ -f "$runs/$task/$name.log" ] && members+=("$name.log")
  [ ${#members[@]} -gt 0 ] || { echo "nothing to pack for $task/$name"; return 0; }
  mkdir -p "$out"
  # A running job may append to its logs meanwhile: tar's status 1 ("file changed as we read it") is fine.
  tar -cf "$tarball" -C "$runs/$task" --warning=no-file-changed --exclude='model_*.pt' "${members[@]}" || [ $? -eq 1 ]
  if last=$(last_checkpoint "$runs" "$task" "$name"); then
    tar -rf "$tarball" -C "$runs/$task" "$name/$(basename "$last")"
  fi
  gzip -f "$tarball"
  echo "packed: $tarball.gz"
}

# Unpack DIR/TASK-NAME.tar.gz into RUNS/TASK/NAME; with a third argument "missing", only runs that RUNS
# lacks (a run folder that exists is newer than a tarball of it).
unpack_runs() {
  local dir=$1 runs=$2 only=${3:-} tarball name task run
  for tarball in "$dir"/*.tar.gz; do
    [ -e "$tarball" ] || continue
    name=$(basename "$tarball" .tar.gz)
    [[ $name == *-* ]] || continue  # not a packed run
    task=${name%%-*} run=${name#*-}
    [ "$only" = missing ] && [ -d "$runs/$task/$run" ] && continue
    mkdir -p "$runs/$task"
    tar -xzf "$tarball" -C "$runs/$task"
    echo "unpacked: $runs/$task/$run (from $tarball)"
  done
}
