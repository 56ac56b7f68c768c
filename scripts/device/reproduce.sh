# The reproduction (issues 6, 8, 11) in two device calls after staging the devpack (one H100):
#   bash scripts/device/reproduce.sh explore MINUTES  # 4 recipes trained side by side, quick-evaluated;
#                                                     # the best baseline calibrates the Joule coefficient
#   bash scripts/device/reproduce.sh finish MINUTES   # the best thermal recipe trained on with that
#                                                     # coefficient; a1_thermal_adaptive fine-tuned from it
# State between calls lives in $RUNS (the tree is sent afresh with every call); each run comes back as
# $OUT/<task>-<run>.tar.gz, the quick evaluations and choices as $OUT/<stage>.json.
source scripts/device/setup.sh
stage=$1; minutes=$2

# Recipes: the fast preset as it is, and with commands focused on forward walking.
recipe() {
  case $1 in
    fast) ;;
    fwd) echo "--set env.commands.lin_vel_x=[0.0,1.2] --set env.commands.lin_vel_y=[-0.3,0.3]" \
              "--set env.commands.ang_vel_yaw=[-0.6,0.6]" ;;
  esac
}

quick_eval() {  # TASK RUN TAG VX MINUTES [--set ...]: endurance JSON of the run's export in $RUNS/eval/
  mkdir -p "$RUNS/eval"
  python -m legged_thermal.eval.endurance --policy "$RUNS/$1/$2/exported/policy.pt" --device cuda \
    --num-envs 16 --vx "$4" --minutes "$5" --json "${@:6}" 2>&1 | quiet | tail -1 > "$RUNS/eval/$1-$2-$3.json"
}

pack() {  # TASK RUN: the run folder with its last checkpoint only, and its console log
  local last
  last=$(ls -v "$RUNS/$1/$2"/model_*.pt | tail -1)
  tar -cf "$OUT/$1-$2.tar" -C "$RUNS/$1" --exclude='model_*.pt' "$2" "$2.log"
  tar -rf "$OUT/$1-$2.tar" -C "$RUNS/$1" "$2/$(basename "$last")"
  gzip -f "$OUT/$1-$2.tar"
}

best() {  # TASK RUN...: the run with the smallest 1 m/s tracking error among those without falls
  local task=$1; shift
  python - "$RUNS/eval" "$task" "$@" <<'PY'
import json, sys
folder, task, runs = sys.argv[1], sys.argv[2], sys.argv[3:]
def score(run):
    try:
        r = json.load(open(f"{folder}/{task}-{run}-walk.json"))
    except (OSError, ValueError):
        return (1, 9.9)
    return (int(r["falls"] > 0), r["vx_error_mean"])
print(min(runs, key=score))
PY
}

summary() {  # STAGE: every quick evaluation, the choices and k in one JSON
  python - "$RUNS" "$1" > "$OUT/$1.json" <<'PY'
import json, pathlib, sys
runs = pathlib.Path(sys.argv[1])
out = {"stage": sys.argv[2], "evals": {}}
for f in sorted((runs / "eval").glob("*.json")):
    try:
        out["evals"][f.stem] = json.loads(f.read_text())
    except ValueError:
        out["evals"][f.stem] = f.read_text()[-2000:]
for name in ("best_baseline", "best_thermal", "joule_coeff"):
    p = runs / name
    out[name] = p.read_text().strip() if p.exists() else None
c = runs / "calibrate.json"
out["calibrate"] = json.loads(c.read_text()) if c.exists() and c.stat().st_size else None
print(json.dumps(out))
PY
  cat "$OUT/$1.json" | head -c 3000; echo
}

case $stage in
  explore)
    # compile the simulator's and the env's kernels once before four processes need them
    python -m legged_thermal.bench --mode env --device cuda --num-envs 64 --steps 5 2>&1 | quiet | tail -1
    for task in a1_baseline a1_thermal; do
      for r in fast fwd; do
        bash scripts/device/train.sh "$task" "$r" "$minutes" $(recipe "$r") &
      done
    done
    wait
    for task in a1_baseline a1_thermal; do
      for r in fast fwd; do quick_eval "$task" "$r" walk 1.0 1 & done
    done
    wait
    best a1_baseline fast fwd > "$RUNS/best_baseline"
    best a1_thermal fast fwd > "$RUNS/best_thermal"
    python -m legged_thermal.eval.calibrate \
      --policy "$RUNS/a1_baseline/$(cat "$RUNS/best_baseline")/exported/policy.pt" --device cuda --json \
      2>&1 | quiet | tail -1 > "$RUNS/calibrate.json"
    python -c "import json,sys; print(json.load(open(sys.argv[1]))['joule_coeff'])" "$RUNS/calibrate.json" \
      > "$RUNS/joule_coeff"
    for task in a1_baseline a1_thermal; do for r in fast fwd; do pack "$task" "$r"; done; done
    summary explore ;;
  finish)
    k=$(cat "$RUNS/joule_coeff" 2>/dev/null || echo None); r=$(cat "$RUNS/best_thermal"); b=$(cat "$RUNS/best_baseline")
    [ "$k" = None ] && { echo "no calibrated coefficient in $RUNS/joule_coeff"; exit 5; }
    start=$(ls -v "$RUNS/a1_thermal/$r"/model_*.pt | tail -1)
    bash scripts/device/train.sh a1_thermal "$r" "$minutes" $(recipe "$r") --set "env.thermal.joule_coeff=$k" &
    bash scripts/device/train.sh a1_thermal_adaptive "$r" "$minutes" $(recipe "$r") \
      --set "env.thermal.joule_coeff=$k" --checkpoint "$start" &
    wait
    rm -f "$RUNS"/eval/*
    for task in a1_baseline a1_thermal a1_thermal_adaptive; do
      run=$r; [ $task = a1_baseline ] && run=$b
      quick_eval "$task" "$run" walk 1.0 1 --set "env.thermal.joule_coeff=$k" &
      quick_eval "$task" "$run" cold 1.2 2 --set "env.thermal.joule_coeff=$k" &
    done
    wait
    pack a1_thermal "$r"; pack a1_thermal_adaptive "$r"
    summary finish ;;
  *) echo "unknown stage '$stage': expected explore or finish"; exit 2 ;;
esac
