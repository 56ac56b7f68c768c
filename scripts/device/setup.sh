#!/usr/bin/env bash
# Sourced by the device scripts, and first in a device command that runs several of them
# (`source scripts/device/setup.sh && bash scripts/device/train.sh ...`; ../shared/device/README.md):
# the staged packages, the project installed without dependencies, NCCL multicast off, $RUNS, and the
# helpers quiet, last_checkpoint, pack_run and unpack_carried.
set -euo pipefail
test -f /tmp/site/.complete || { echo 'stage the devpack first'; exit 3; }
export PYTHONPATH=/tmp/site
export NCCL_NVLS_ENABLE=0
# The copy of the tree here has no .git: pass the commit in, e.g. LEGGED_THERMAL_GIT_COMMIT=abc1234 bash ...
export LEGGED_THERMAL_GIT_COMMIT=${LEGGED_THERMAL_GIT_COMMIT:-unknown}
# Run folders live outside the tree, which every call replaces: $RUNS/TASK/NAME, console $RUNS/TASK/NAME.log.
export RUNS=${RUNS:-/tmp/lt_runs}
: "${OUT:?is not set: the device machine sets it}"
mkdir -p "$RUNS" "$OUT"

# Installed once per machine. Scripts started side by side take turns (flock), so that they do not race
# on pip's files, and the later ones find the install done.
if ! python -c "import legged_thermal.envs" 2>/dev/null; then
  (
    flock 9
    if ! python -c "import legged_thermal.envs" 2>/dev/null; then
      pip install -q --no-deps --no-build-isolation -e . 2>&1 | { grep -v "Running pip as the 'root'" || true; } | tail -3
      # The device's setuptools makes a lenient editable install that ignores package_dir; link the
      # mapped folders into the package on this (throw-away) copy of the checkout instead.
      python -c "import legged_thermal.envs" 2>/dev/null || for d in envs rewards thermal resources; do
        [ -e "legged_thermal/$d" ] || ln -s "../$d" "legged_thermal/$d"
      done
      python -c "import legged_thermal.envs" || { echo "install failed"; exit 4; }
    fi
  ) 9>/tmp/lt_setup.lock
fi
if [ -z "${LT_SETUP_DONE:-}" ]; then  # the card, once per command
  nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
  export LT_SETUP_DONE=1
fi

# stdin to stdout without Warp's and MuJoCo-Warp's kernel-cache lines.
quiet() { grep -v -E '^Module |^Warp |^   |took [0-9.]+ ms|Storing git diff' || true; }

# The newest checkpoint of run TASK NAME under $RUNS (no output and status 1 when it has none).
last_checkpoint() { ls -v "$RUNS/$1/$2"/model_*.pt 2>/dev/null | tail -1 | grep .; }

# $OUT/TASK-NAME.tar.gz: the run folder TASK NAME with its last checkpoint only, and its console log.
pack_run() {
  local task=$1 name=$2 tarball="$OUT/$1-$2.tar" last members=()
  [ -d "$RUNS/$task/$name" ] && members+=("$name")
  [ -f "$RUNS/$task/$name.log" ] && members+=("$name.log")
  [ ${#members[@]} -gt 0 ] || { echo "nothing to pack for $task/$name"; return 0; }
  tar -cf "$tarball" -C "$RUNS/$task" --exclude='model_*.pt' "${members[@]}"
  if last=$(last_checkpoint "$task" "$name"); then
    tar -rf "$tarball" -C "$RUNS/$task" "$name/$(basename "$last")"
  fi
  gzip -f "$tarball"
  echo "packed: $tarball.gz"
}

# Runs carried into this call as DIR/TASK-NAME.tar.gz (default logs/device/carry) that $RUNS lacks,
# unpacked so that they continue: a machine taken back between calls loses only the call in flight.
unpack_carried() {
  local tarball name task run
  for tarball in "${1:-logs/device/carry}"/*.tar.gz; do
    [ -e "$tarball" ] || continue
    name=$(basename "$tarball" .tar.gz)
    task=${name%%-*}  # task names have no "-"
    run=${name#*-}
    [ -d "$RUNS/$task/$run" ] && continue
    mkdir -p "$RUNS/$task"
    tar -xzf "$tarball" -C "$RUNS/$task"
    echo "carried in: $task/$run"
  done
}
