#!/usr/bin/env bash
# Evaluate exported policies on this host's CPU cores, side by side (e.g. while its GPU trains):
#
#   bash scripts/evaluate_parallel.sh [--out DIR] [--jobs N] [--limit S] LABEL=POLICY... [-- EVALUATION...]
#
# POLICY is an exported policy.pt (e.g. logs/a1_thermal/rob1/exported/policy.pt) or a shipped policy's
# name. EVALUATION picks what runs for every policy (default: flat rough robustness):
#   flat        the 30-minute endurance scenario (1 m/s, 3 kg, 16 robots)  -> LABEL-endurance.json
#   rough       the same on the rough ground (--terrain rough)             -> LABEL-endurance-rough.json
#   robustness  the robustness table in three groups of conditions         -> LABEL-robustness-K.json
#   sim2sim     30 minutes on MuJoCo Menagerie's A1                        -> LABEL-sim2sim.json
#   mismatch    the five thermal conditions of the mismatch evaluation     -> LABEL-mismatch-K.json
#               (nominal, Joule x 0.7, 1.3, 1.5, ambient 35 C), one job each
#   governor    the same five with the thermal governor                    -> LABEL-governor-K.json
#   standing    30 minutes standing with 3 kg (--vx 0)                     -> LABEL-vx0-endurance.json
#   commands    the command table (forward, backward, sideways, turning)   -> LABEL-commands.json
#   all         every evaluation above
# python -m legged_thermal.eval.scorecard DIR LABEL then judges LABEL's files against the criteria.
# Every job is plain MuJoCo on one thread (OMP_NUM_THREADS=1), N at a time (default: the cores less 4,
# which training runs beside it keep), each cut off after S seconds (default: no limit). Each job's JSON
# line goes to DIR/NAME.json and its console to DIR/NAME.log (default DIR logs/eval_parallel); a job that
# fails or runs out of time leaves only its log. Paths are relative to the project root. Exit status 2
# for bad arguments.
set -euo pipefail
cd "$(dirname "$0")/.."
usage="usage: bash scripts/evaluate_parallel.sh [--out DIR] [--jobs N] [--limit S] LABEL=POLICY... [-- flat|rough|robustness|sim2sim|mismatch|governor|standing|commands|all ...]"
bad() { echo "evaluate_parallel.sh: $1" >&2; echo "$usage" >&2; exit 2; }

out=logs/eval_parallel jobs=$(( $(nproc) > 5 ? $(nproc) - 4 : 1 )) limit=0
while [ $# -gt 0 ]; do
  case $1 in
    --out) [ $# -ge 2 ] || bad "--out needs a folder"; out=$2; shift 2 ;;
    --jobs) [ $# -ge 2 ] || bad "--jobs needs a number"; jobs=$2; shift 2 ;;
    --limit) [ $# -ge 2 ] || bad "--limit needs seconds"; limit=$2; shift 2 ;;
    -h|--help) echo "$usage"; exit 0 ;;
    -*) bad "unknown option '$1'" ;;
    *) break ;;
  esac
done
[[ $jobs =~ ^[1-9][0-9]*$ ]] || bad "--jobs must be a positive integer, got '$jobs'"
[[ $limit =~ ^[0-9]+$ ]] || bad "--limit must be a whole number of seconds (0: none), got '$limit'"
specs=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do specs+=("$1"); shift; done
[ $# -gt 0 ] && shift  # the "--"
evaluations=("$@")
[ ${#evaluations[@]} -gt 0 ] || evaluations=(flat rough robustness)
known=(flat rough robustness sim2sim mismatch governor standing commands)
[ "${evaluations[*]}" != all ] || evaluations=("${known[@]}")
[ ${#specs[@]} -gt 0 ] || bad "expected at least one LABEL=POLICY"

groups=("nominal rough joints_1 joints_2 joints_3" "strength_0.8 latency_20ms latency_40ms payload_0kg payload_5kg"
  "push_40N push_50N push_60N menagerie")
mismatch=(nominal joule_scale=0.7 joule_scale=1.3 joule_scale=1.5 ambient=35)
jobfile=$(mktemp)
trap 'rm -f "$jobfile"' EXIT
# One job: NAME and the evaluation's arguments after python -m legged_thermal.eval.
job() { local name=$1; shift; printf '%s\t%s\n' "$name" "$*" >> "$jobfile"; }
for spec in "${specs[@]}"; do
  [[ $spec == *=* ]] || bad "'$spec': expected LABEL=POLICY"
  label=${spec%%=*} policy=${spec#*=}
  [[ $label =~ ^[A-Za-z0-9_.-]+$ ]] || bad "label '$label': expected letters, digits, '_', '.' and '-'"
  [ -f "$policy" ] || [ -f "resources/policies/$policy/policy.pt" ] || bad "no policy '$policy' for '$label'"
  for evaluation in "${evaluations[@]}"; do
    case $evaluation in
      flat) job "$label-endurance" endurance --policy "$policy" --device cpu --json --quiet ;;
      rough) job "$label-endurance-rough" endurance --policy "$policy" --device cpu --terrain rough --json --quiet ;;
      robustness)
        for k in "${!groups[@]}"; do
          args=()
          for condition in ${groups[$k]}; do args+=(--condition "$condition"); done
          job "$label-robustness-$k" robustness --policy "$policy" --device cpu "${args[@]}" --json --quiet
        done ;;
      sim2sim) job "$label-sim2sim" sim2sim --policy "$policy" --json --quiet ;;
      mismatch|governor)
        governor=$([ "$evaluation" = governor ] && echo --governor || true)
        for k in "${!mismatch[@]}"; do
          # shellcheck disable=SC2086  # an empty $governor is no argument
          job "$label-$evaluation-$k" thermal_mismatch --policy "$policy" --device cpu --condition "${mismatch[$k]}" \
            $governor --json
        done ;;
      standing) job "$label-vx0-endurance" endurance --policy "$policy" --device cpu --vx 0 --json --quiet ;;
      commands) job "$label-commands" commands --policy "$policy" --device cpu --json --quiet ;;
      *) bad "unknown evaluation '$evaluation': expected one of ${known[*]} or all" ;;
    esac
  done
done

mkdir -p "$out"
echo "evaluate_parallel.sh: $(wc -l < "$jobfile") jobs, $jobs at a time$([ "$limit" = 0 ] || echo ", each at most $limit s"), into $out"
export OMP_NUM_THREADS=1 out limit
# The job's last console line (its JSON) into OUT/NAME.json; a job that fails or runs out of time leaves
# only its log.
run_job() {
  local name=$1 args=$2 status=0
  rm -f "$out/$name.json"  # an earlier call's
  # shellcheck disable=SC2086  # the arguments were written space-separated and hold no spaces
  timeout "$limit" python -m legged_thermal.eval.$args > "$out/$name.log" 2>&1 || status=$?
  if [ "$status" = 0 ]; then tail -1 "$out/$name.log" > "$out/$name.json"; fi
  echo "$name: exit $status"
}
export -f run_job
tr '\t' '\n' < "$jobfile" | xargs -d '\n' -n 2 -P "$jobs" bash -c 'run_job "$1" "$2"' _
