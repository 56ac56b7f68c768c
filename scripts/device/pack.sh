#!/usr/bin/env bash
# Pack runs into $OUT on the device machine, e.g. after a call that was cut off before train.sh packed:
#   bash scripts/device/pack.sh TASK NAME...
# writes $OUT/TASK-NAME.tar.gz: the run folder $RUNS/TASK/NAME with its last checkpoint only, and its log.
set -euo pipefail
cd "$(dirname "$0")/../.."
[ $# -ge 2 ] || { echo "usage: bash scripts/device/pack.sh TASK NAME..." >&2; exit 2; }
source scripts/device/setup.sh
task=$1; shift
for name in "$@"; do
  [ -d "$RUNS/$task/$name" ] || { echo "pack.sh: no run '$RUNS/$task/$name'" >&2; exit 2; }
done
for name in "$@"; do pack_run "$task" "$name"; done
