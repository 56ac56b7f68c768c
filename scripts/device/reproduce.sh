# The reproduction (issues 6, 8, 11) on one GPU, after staging the devpack:
#   bash scripts/device/reproduce.sh baseline MINUTES  # train a1_baseline (fast preset), calibrate the
#                                                      # Joule coefficient on it, evaluate it
#   bash scripts/device/reproduce.sh thermal MINUTES   # a1_thermal and a1_thermal_adaptive side by side,
#                                                      # started from the baseline's networks; a second
#                                                      # call continues the runs. CBF_WEIGHTS="0.02 0.01"
#                                                      # trains one a1_thermal run per weight
#   bash scripts/device/reproduce.sh mirror MINUTES    # both thermal tasks continued from their w0.02 runs
#                                                      # with the mirror loss (MIRROR_COEFF, default 0.5)
#   bash scripts/device/reproduce.sh single MINUTES    # a1_thermal from random networks in one run (presets
#                                                      # fast + fast_thermal); a second call continues it
#   bash scripts/device/reproduce.sh cool MINUTES      # a1_thermal from the shipped baseline with the CBF term,
#                                                      # the mirror loss and no curricula (run "cool")
#   bash scripts/device/reproduce.sh track MINUTES     # from cool, side by side, one run per VARIANTS entry:
#                                                      # tracking weight and calf torque terms (issue 8)
# A call takes MINUTES + about 1.5 min, + 2.5 min for the kernel compile on a fresh machine, + the quick
# evaluations (EVAL_MINUTES of walking, default 2; EVAL=0 skips them). The call limit is 10 min: 8 quick
# evaluations of 10 minutes side by side did not end within 3.5 min (H200, 2026-12-13).
# thermal without a baseline stage before it starts from the shipped resources/policies/a1_baseline.
# State between calls lives in $RUNS. Each run comes back as $OUT/<task>-<run>.tar.gz (its last checkpoint
# and logs), packed before the quick evaluations so that a call cut short still returns it, and the quick
# evaluations (GPU, Newton) as $OUT/<stage>.json. A machine can be taken back between calls (it happened
# twice on 2026-12-13): copy the tarballs to logs/device/carry/ here and name that folder in the next
# call's `carry` (not in a staging call: a devpack part leaves no room); runs missing from $RUNS are
# unpacked from there and continue.
source scripts/device/setup.sh
stage=$1; minutes=$2

quick_eval() {  # TASK RUN TAG VX MINUTES [--set ...]: endurance JSON of the run's export in $RUNS/eval/
  mkdir -p "$RUNS/eval"
  python -m legged_thermal.eval.endurance --policy "$RUNS/$1/$2/exported/policy.pt" --device cuda \
    --num-envs 16 --vx "$4" --minutes "$5" --json "${@:6}" 2>&1 | quiet | tail -1 > "$RUNS/eval/$1-$2-$3.json"
}

quick_evals() {  # TASK RUN [--set ...]: 1 m/s walking (EVAL_MINUTES, default 2) and the cold test, in the background
  quick_eval "$1" "$2" walk 1.0 "${EVAL_MINUTES:-2}" "${@:3}" &
  quick_eval "$1" "$2" cold 1.2 2 "${@:3}" &
}

pack() {  # TASK RUN: the run folder with its last checkpoint only, and its console log
  local last
  last=$(last_checkpoint "$1" "$2")
  tar -cf "$OUT/$1-$2.tar" -C "$RUNS/$1" --exclude='model_*.pt' "$2" "$2.log"
  tar -rf "$OUT/$1-$2.tar" -C "$RUNS/$1" "$2/$(basename "$last")"
  gzip -f "$OUT/$1-$2.tar"
}

summary() {  # STAGE: every quick evaluation and the calibration in one JSON
  python - "$RUNS" "$1" > "$OUT/$1.json" <<'PY'
import json, pathlib, sys
runs = pathlib.Path(sys.argv[1])
out = {"stage": sys.argv[2], "evals": {}}
for f in sorted((runs / "eval").glob("*.json")):
    try:
        out["evals"][f.stem] = json.loads(f.read_text())
    except ValueError:
        out["evals"][f.stem] = f.read_text()[-2000:]
c = runs / "calibrate.json"
out["calibrate"] = json.loads(c.read_text()) if c.exists() and c.stat().st_size else None
print(json.dumps(out))
PY
  python -c "import json,sys; d=json.load(open(sys.argv[1])); print({k: {m: v.get(m) for m in
    ('minutes_to_protection', 'falls', 'vx_mean', 'vx_error_mean')} if isinstance(v, dict) else v
    for k, v in d['evals'].items()})" "$OUT/$1.json"
}

rm -rf "$RUNS/eval"
for tarball in logs/device/carry/*.tar.gz; do  # runs carried in from a machine since taken back
  [ -e "$tarball" ] || continue
  name=$(basename "$tarball" .tar.gz); task=${name%-*}; run=${name##*-}
  [ -d "$RUNS/$task/$run" ] && continue
  mkdir -p "$RUNS/$task" && tar -xzf "$tarball" -C "$RUNS/$task" && echo "carried in: $task/$run"
done
# Compile the simulator's and the env's kernels once (155 s on a fresh H200, seconds when cached) before
# runs side by side would compile them at the same time.
python -m legged_thermal.bench --mode env --device cuda --num-envs 64 --steps 5 2>&1 | quiet | tail -1 | cut -c1-200
case $stage in
  baseline)
    bash scripts/device/train.sh a1_baseline fast "$minutes"
    python -m legged_thermal.eval.calibrate --policy "$RUNS/a1_baseline/fast/exported/policy.pt" \
      --device cuda --json 2>&1 | quiet | tail -1 > "$RUNS/calibrate.json"
    k=$(python -c "import json,sys; print(json.load(open(sys.argv[1]))['joule_coeff'])" "$RUNS/calibrate.json")
    echo "$k" > "$RUNS/joule_coeff"; echo "joule_coeff: $k"
    pack a1_baseline fast; cp "$RUNS/calibrate.json" "$OUT/"
    if [ "${EVAL:-1}" = 1 ]; then
      quick_evals a1_baseline fast --set "env.thermal.joule_coeff=$k"
      wait
    fi
    summary baseline ;;
  thermal)
    # One a1_thermal run per CBF weight in $CBF_WEIGHTS (default: the task's 0.02) and a1_thermal_adaptive
    # with the first weight, started from the baseline (run names w<weight>); SCRATCH=1 adds an a1_thermal
    # run from random networks with the first weight (s<weight>), launched by torchrun. All side by side.
    # ENTROPY=0.003 sets PPO's entropy coefficient of every run (the CPU fine-tune's noise grew at 0.01).
    weights=(${CBF_WEIGHTS:-0.02})
    k_args=(); [ -s "$RUNS/joule_coeff" ] && k_args=(--set "env.thermal.joule_coeff=$(cat "$RUNS/joule_coeff")")
    init=(--init-from resources/policies/a1_baseline/checkpoint.pt)
    last=$(last_checkpoint a1_baseline fast) && init=(--init-from "$last")
    runs=(); for w in "${weights[@]}"; do runs+=("a1_thermal w$w"); done
    runs+=("a1_thermal_adaptive w${weights[0]}")
    [ "${SCRATCH:-0}" = 1 ] && runs+=("a1_thermal s${weights[0]}")
    for entry in "${runs[@]}"; do
      read -r task run <<< "$entry"
      start_args=(); [ "${run:0:1}" = w ] && start_args=("${init[@]}")
      last_checkpoint "$task" "$run" >/dev/null && start_args=()
      # The run from scratch goes through torchrun with one process (issue 10's single-GPU check).
      launch=python; [ "${run:0:1}" = s ] && launch="python -m torch.distributed.run --standalone --nproc_per_node=1"
      LAUNCH=$launch bash scripts/device/train.sh "$task" "$run" "$minutes" "${k_args[@]}" "${start_args[@]}" \
        --set "rewards.motor_temperature_cbf.weight=${run:1}" ${ENTROPY:+--set train.ppo.entropy_coef=$ENTROPY} &
    done
    wait
    for entry in "${runs[@]}"; do read -r task run <<< "$entry"; pack "$task" "$run"; done
    if [ "${EVAL:-1}" = 1 ]; then
      for entry in "${runs[@]}"; do
        read -r task run <<< "$entry"
        quick_evals "$task" "$run" "${k_args[@]}"
      done
      wait
    fi
    summary thermal ;;
  mirror)
    # a1_thermal and a1_thermal_adaptive side by side with rsl-rl's mirror loss (coefficient $MIRROR_COEFF,
    # default 0.5), started from the last checkpoint of each task's w0.02 run (carried in) as runs m<coeff>;
    # CBF weight 0.02, ENTROPY as above. A second call continues them.
    coeff=${MIRROR_COEFF:-0.5}
    runs=("a1_thermal m$coeff" "a1_thermal_adaptive m$coeff")
    for entry in "${runs[@]}"; do
      read -r task run <<< "$entry"
      start_args=(--init-from "$(last_checkpoint "$task" w0.02)")
      last_checkpoint "$task" "$run" >/dev/null && start_args=()
      bash scripts/device/train.sh "$task" "$run" "$minutes" "${start_args[@]}" \
        --set rewards.motor_temperature_cbf.weight=0.02 ${ENTROPY:+--set train.ppo.entropy_coef=$ENTROPY} \
        --set train.ppo.symmetry.use_mirror_loss=true --set "train.ppo.symmetry.mirror_loss_coeff=$coeff" &
    done
    wait
    for entry in "${runs[@]}"; do read -r task run <<< "$entry"; pack "$task" "$run"; done
    summary mirror ;;
  single)
    # Issue 6's one run: a1_thermal (TASK) from random networks with the fast and fast_thermal presets,
    # MINUTES of training per call; the quick evaluations as in the other stages.
    task=${TASK:-a1_thermal}
    bash scripts/device/train.sh "$task" single "$minutes" --preset fast_thermal
    pack "$task" single
    if [ "${EVAL:-1}" = 1 ]; then
      quick_evals "$task" single
      wait
    fi
    summary single ;;
  cool|track)
    # Issue 8 on the GPU alone. cool: a1_thermal from the shipped baseline's checkpoint with CBF 0.02, the
    # mirror loss 0.2 and entropy 0.003 (the thermal and mirror stages in one run) and without the fast
    # preset's curricula (randomisation and CBF ramps), which are for runs from random networks.
    # track: side by side from cool's last checkpoint, one run per entry NAME:TRACKING:TORQUE:JOINTS of
    # VARIANTS: tracking weight TRACKING (ft12's 2.0), `torques_l2` at weight TORQUE over the joints
    # JOINTS (sim order, calves 2,5,8,11; empty = all). INIT=CHECKPOINT starts track from another checkpoint
    # (e.g. one rebuilt from a shipped export, python -m legged_thermal.learning.rebuild, carried in).
    # A second call of either continues its runs.
    ft_args=(--set rewards.motor_temperature_cbf.weight=0.02 --set 'rewards.motor_temperature_cbf.weight_ramp_steps=[0,0]'
      --set env.randomisation_ramp_steps=0 --set train.ppo.entropy_coef=0.003
      --set train.ppo.symmetry.use_mirror_loss=true --set train.ppo.symmetry.mirror_loss_coeff=0.2)
    if [ "$stage" = cool ]; then
      variants=("cool:1.0:0:"); init=resources/policies/a1_baseline/checkpoint.pt
    else
      read -r -a variants <<< "${VARIANTS:-t2:2.0:0: t2c:2.0:-0.002:2,5,8,11 t2r:2.0:-0.003:8,11}"
      init=${INIT:-$(last_checkpoint a1_thermal cool)}
      [ -n "$init" ] || { echo "track: no checkpoint of a1_thermal/cool in $RUNS and no INIT"; exit 2; }
    fi
    runs=()
    for v in "${variants[@]}"; do
      IFS=: read -r run tracking torque joints <<< "$v"; runs+=("a1_thermal $run")
      start_args=(--init-from "$init"); last_checkpoint a1_thermal "$run" >/dev/null && start_args=()
      bash scripts/device/train.sh a1_thermal "$run" "$minutes" "${start_args[@]}" "${ft_args[@]}" \
        --set "rewards.track_lin_vel_xy_exp.weight=$tracking" --set "rewards.torques_l2.weight=$torque" \
        --set "rewards.torques_l2.joints=[$joints]" &
    done
    wait
    for entry in "${runs[@]}"; do read -r task run <<< "$entry"; pack "$task" "$run"; done
    if [ "${EVAL:-1}" = 1 ]; then
      for entry in "${runs[@]}"; do read -r task run <<< "$entry"; quick_evals "$task" "$run"; done
      wait
    fi
    summary "$stage" ;;
  *) echo "unknown stage '$stage': expected baseline, thermal, mirror, single, cool or track"; exit 2 ;;
esac
