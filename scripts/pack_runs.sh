#!/usr/bin/env bash
# Pack runs into an output folder, e.g. runs that train_seeds.sh did not get to pack (a job stopped at
# its time limit):
#
#   bash scripts/pack_runs.sh [--out DIR] [--runs DIR] TASK NAME...
#
# writes DIR/TASK-NAME.tar.gz (default DIR logs/packed): the run folder RUNS/TASK/NAME (--runs, default
# logs) with its last checkpoint only, and its console RUNS/TASK/NAME.log. Exit status 2 for bad arguments.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/runs.sh
usage="usage: bash scripts/pack_runs.sh [--out DIR] [--runs DIR] TASK NAME..."
bad() { echo "pack_runs.sh: $1" >&2; echo "$usage" >&2; exit 2; }

out=logs/packed runs_dir=logs
while [ $# -gt 0 ]; do
  case $1 in
    --out) [ $# -ge 2 ] || bad "--out needs a folder"; out=$2; shift 2 ;;
    --runs) [ $# -ge 2 ] || bad "--runs needs a folder"; runs_dir=$2; shift 2 ;;
    -h|--help) echo "$usage"; exit 0 ;;
    -*) bad "unknown option '$1'" ;;
    *) break ;;
  esac
done
[ $# -ge 2 ] || bad "expected a task and at least one run name"
task=$1; shift
for name in "$@"; do
  [ -d "$runs_dir/$task/$name" ] || bad "no run '$runs_dir/$task/$name'"
done
for name in "$@"; do pack_run "$runs_dir" "$task" "$name" "$out"; done
