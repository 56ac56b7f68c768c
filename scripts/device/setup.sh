# Sourced at the start of every device command (see ../shared/device/README.md): the staged packages,
# the project installed without dependencies, quiet kernel-cache lines, NCCL multicast off.
test -f /tmp/site/.complete || { echo 'stage the devpack first'; exit 3; }
export PYTHONPATH=/tmp/site
export NCCL_NVLS_ENABLE=0
export RUNS=${RUNS:-/tmp/lt_runs}
mkdir -p "$RUNS" "$OUT"
pip install -q --no-deps --no-build-isolation -e . >/dev/null 2>&1 || pip install --no-deps --no-build-isolation -e .
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
quiet() { grep -v -E '^Module |^Warp |^   |took [0-9.]+ ms|Storing git diff' ; }
