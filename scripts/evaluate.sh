#!/usr/bin/env bash
# The paper's evaluation of exported policies (3 kg on the back, motors from 35 C at 25 C ambient):
#
#   bash scripts/evaluate.sh [--out DIR] [--device cpu|cuda] [--minutes M] [--no-gait] [POLICY...] [-- ENDURANCE_ARGS...]
#
# POLICY is a shipped policy's name (resources/policies/NAME/policy.pt) or LABEL=PATH of an exported
# policy.pt; default: every shipped policy. For each, one after the other:
#   DIR/LABEL-endurance.json   M simulated minutes (default 30) at 1 m/s, 16 robots, overheat protection
#   DIR/LABEL-headroom.json    the torque factor that would keep every motor under T_max for M minutes
#   DIR/LABEL-cold-1.2.json    2 minutes at 1.2 m/s from cold (docs/THERMAL.md#the-adaptive-barrier)
#   logs/eval/LABEL-endurance.mcap (env 0, every 25th step) and logs/eval/LABEL-gait.mcap (20 s at full
#   rate, for python -m legged_thermal.eval.plots; --no-gait skips it)
# DIR defaults to docs/results. ENDURANCE_ARGS go to both endurance runs, e.g.
# --set env.thermal.joule_coeff=0.45. The simulator follows the device: plain MuJoCo on the CPU (the
# default), Newton on cuda. Two CPU evaluations side by side on 2 cores ran ten times slower than one:
# use OMP_NUM_THREADS=1 for anything run beside this.
set -euo pipefail
cd "$(dirname "$0")/.."
usage="usage: bash scripts/evaluate.sh [--out DIR] [--device cpu|cuda] [--minutes M] [--no-gait] [NAME | LABEL=PATH ...] [-- ENDURANCE_ARGS...]"
bad() { echo "evaluate.sh: $1" >&2; echo "$usage" >&2; exit 2; }

out=docs/results device=cpu minutes=30 gait=1
while [ $# -gt 0 ]; do
  case $1 in
    --out) [ $# -ge 2 ] || bad "--out needs a folder"; out=$2; shift 2 ;;
    --device) [ $# -ge 2 ] || bad "--device needs cpu or cuda"; device=$2; shift 2 ;;
    --minutes) [ $# -ge 2 ] || bad "--minutes needs a value"; minutes=$2; shift 2 ;;
    --no-gait) gait=0; shift ;;
    -h|--help) echo "$usage"; exit 0 ;;
    --) break ;;
    -*) bad "unknown option '$1'" ;;
    *) break ;;
  esac
done
[[ $device =~ ^(cpu|cuda(:[0-9]+)?)$ ]] || bad "--device must be cpu or cuda, got '$device'"
[[ $minutes =~ ^[0-9]+([.][0-9]+)?$ ]] || bad "--minutes must be a number of minutes, got '$minutes'"
labels=() paths=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do
  if [[ $1 == *=* ]]; then
    label=${1%%=*} path=${1#*=}
  else
    label=$1 path=resources/policies/$1/policy.pt
  fi
  [[ $label =~ ^[A-Za-z0-9_.-]+$ ]] || bad "label '$label': expected letters, digits, '_', '.' and '-'"
  [ -f "$path" ] || bad "no policy '$path' for '$1': expected a shipped policy's name ($(ls resources/policies | paste -sd' ')) or LABEL=PATH of a policy.pt"
  labels+=("$label") paths+=("$path")
  shift
done
[ $# -gt 0 ] && shift  # the "--"
extra=("$@")
if [ ${#labels[@]} -eq 0 ]; then
  for path in resources/policies/*/policy.pt; do
    labels+=("$(basename "$(dirname "$path")")") paths+=("$path")
  done
fi

# FILE COMMAND...: the command's last output line (its JSON) into FILE, which a failed command leaves as it was.
last_line_to() {
  local file=$1
  shift
  "$@" | tail -1 > "$file.part"
  mv "$file.part" "$file"
}

mcaps=logs/eval
mkdir -p "$mcaps" "$out"
for i in "${!labels[@]}"; do
  label=${labels[$i]} policy=${paths[$i]}
  echo "== $label ($policy)"
  last_line_to "$out/$label-endurance.json" python -m legged_thermal.eval.endurance --policy "$policy" \
    --minutes "$minutes" --num-envs 16 --device "$device" --mcap "$mcaps/$label-endurance.mcap" --mcap-every 25 \
    --json "${extra[@]}"
  last_line_to "$out/$label-headroom.json" python -m legged_thermal.eval.headroom "$out/$label-endurance.json" \
    --minutes "$minutes" --json
  last_line_to "$out/$label-cold-1.2.json" python -m legged_thermal.eval.endurance --policy "$policy" \
    --minutes 2 --vx 1.2 --num-envs 16 --device "$device" --json "${extra[@]}"
  if [ "$gait" = 1 ]; then
    python play.py --policy "$policy" --seconds 20 --device "$device" --mcap "$mcaps/$label-gait.mcap"
  fi
done
