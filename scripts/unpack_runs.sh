#!/usr/bin/env bash
# Unpack packed runs (TASK-NAME.tar.gz from train_seeds.sh or pack_runs.sh, e.g. copied back from a
# cluster) into run folders:
#
#   bash scripts/unpack_runs.sh [--runs DIR] FOLDER
#
# Every FOLDER/TASK-NAME.tar.gz becomes RUNS/TASK/NAME (--runs, default logs), ready for
# train.py --task TASK --run-name NAME --resume, --init-from RUNS/TASK/NAME/model_N.pt or
# bash scripts/evaluate.sh LABEL=RUNS/TASK/NAME/exported/policy.pt. Exit status 2 for bad arguments.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/runs.sh
usage="usage: bash scripts/unpack_runs.sh [--runs DIR] FOLDER"
bad() { echo "unpack_runs.sh: $1" >&2; echo "$usage" >&2; exit 2; }

runs_dir=logs
while [ $# -gt 0 ]; do
  case $1 in
    --runs) [ $# -ge 2 ] || bad "--runs needs a folder"; runs_dir=$2; shift 2 ;;
    -h|--help) echo "$usage"; exit 0 ;;
    -*) bad "unknown option '$1'" ;;
    *) break ;;
  esac
done
[ $# -eq 1 ] || bad "expected one folder of packed runs"
dir=$1
[ -d "$dir" ] || bad "no folder '$dir'"
found=$(unpack_runs "$dir" "$runs_dir")
[ -n "$found" ] && echo "$found" || echo "unpack_runs.sh: no TASK-NAME.tar.gz in '$dir'"
