# Sourced at the start of every device command (see ../shared/device/README.md): the staged packages,
# the project installed without dependencies, quiet kernel-cache lines, NCCL multicast off.
test -f /tmp/site/.complete || { echo 'stage the devpack first'; exit 3; }
export PYTHONPATH=/tmp/site
export NCCL_NVLS_ENABLE=0
# The copy of the tree here has no .git: pass the commit in, e.g. LEGGED_THERMAL_GIT_COMMIT=abc1234 bash ...
export LEGGED_THERMAL_GIT_COMMIT=${LEGGED_THERMAL_GIT_COMMIT:-unknown}
export RUNS=${RUNS:-/tmp/lt_runs}
mkdir -p "$RUNS" "$OUT"
# Once per command: the scripts that source this file again (train.sh per run) skip the install, so that
# runs started side by side do not race on pip's files.
if [ -z "${LT_SETUP_DONE:-}" ]; then
  pip install -q --no-deps --no-build-isolation -e . 2>&1 | grep -v "Running pip as the 'root'" | tail -3
  # The device's setuptools makes a lenient editable install that ignores package_dir; link the mapped
  # folders into the package on this (throw-away) copy of the checkout instead.
  python -c "import legged_thermal.envs" 2>/dev/null || for d in envs rewards thermal resources; do
    [ -e "legged_thermal/$d" ] || ln -s "../$d" "legged_thermal/$d"; done
  python -c "import legged_thermal.envs" || { echo "install failed"; exit 4; }
  nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
  export LT_SETUP_DONE=1
fi
quiet() { grep -v -E '^Module |^Warp |^   |took [0-9.]+ ms|Storing git diff' ; }
# The newest checkpoint of run TASK RUN under $RUNS (the empty string and status 1 when it has none).
last_checkpoint() { ls -v "$RUNS/$1/$2"/model_*.pt 2>/dev/null | tail -1 | grep . ; }
