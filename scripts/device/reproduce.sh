# The reproduction (issue 8) in three device calls, after staging the devpack:
#   bash scripts/device/reproduce.sh baseline MINUTES   # train a1_baseline, calibrate the Joule coefficient
#   bash scripts/device/reproduce.sh thermal MINUTES    # train a1_thermal with the calibrated coefficient
#   bash scripts/device/reproduce.sh adaptive MINUTES   # train a1_thermal_adaptive with it
# The coefficient is kept in $RUNS/joule_coeff between calls (the tree is sent afresh with every call);
# record it in resources/robots/a1/thermal.toml afterwards (legged_thermal.eval.calibrate.write_calibration).
source scripts/device/setup.sh
stage=$1; minutes=$2
case $stage in
  baseline)
    bash scripts/device/train.sh a1_baseline "$minutes"
    python -m legged_thermal.eval.calibrate --policy "$RUNS/a1_baseline/fast/exported/policy.pt" \
      --device cuda --json 2>&1 | quiet | tail -1 | tee "$OUT/calibrate.json"
    python -c "import json,sys; print(json.load(open(sys.argv[1]))['joule_coeff'])" "$OUT/calibrate.json" \
      > "$RUNS/joule_coeff"
    echo "joule_coeff: $(cat "$RUNS/joule_coeff")" ;;
  thermal|adaptive)
    task=a1_thermal; [ "$stage" = adaptive ] && task=a1_thermal_adaptive
    k=$(cat "$RUNS/joule_coeff" 2>/dev/null || echo none)
    [ "$k" = none ] || [ "$k" = None ] && { echo "no calibrated coefficient in $RUNS/joule_coeff"; exit 5; }
    bash scripts/device/train.sh "$task" "$minutes" --set "env.thermal.joule_coeff=$k" ;;
  *) echo "unknown stage '$stage': expected baseline, thermal or adaptive"; exit 2 ;;
esac
