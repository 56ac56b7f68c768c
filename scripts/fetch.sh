#!/usr/bin/env bash
# Keep the runs that a device call returned (here, after the call):
#   bash scripts/fetch.sh DIR [DEST]
# DIR is the reply's files_at. Every TASK-NAME.tar.gz in it (from scripts/device/train.sh or pack.sh) is
# copied into logs/device/carry/, from where a later call's carry=["logs/device/carry"] brings it to a
# fresh machine, and unpacked into DEST/TASK/NAME (default DEST: logs/device), e.g. for
# train.py --init-from DEST/TASK/NAME/model_N.pt or scripts/evaluate.sh TASK-NAME=DEST/TASK/NAME/exported/policy.pt.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] && [ $# -le 2 ] || { echo "usage: bash scripts/fetch.sh DIR [DEST]" >&2; exit 2; }
dir=$1 dest=${2:-logs/device}
[ -d "$dir" ] || { echo "fetch.sh: no folder '$dir' (expected the reply's files_at)" >&2; exit 2; }
mkdir -p logs/device/carry
found=0
for tarball in "$dir"/*.tar.gz; do
  [ -e "$tarball" ] || continue
  name=$(basename "$tarball" .tar.gz)
  task=${name%%-*}  # task names have no "-"
  cp -f "$tarball" logs/device/carry/
  mkdir -p "$dest/$task"
  tar -xzf "$tarball" -C "$dest/$task"
  echo "$dest/$task/${name#*-} (and logs/device/carry/$name.tar.gz)"
  found=1
done
[ "$found" = 1 ] || echo "fetch.sh: no *.tar.gz in '$dir'"
for f in "$dir"/*; do
  case $f in *.tar.gz) ;; *) [ -e "$f" ] && echo "also returned: $f" ;; esac
done
