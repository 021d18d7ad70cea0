#!/usr/bin/env bash
# The run behind docs/RESULTS.md: simulate data for all four tasks, train the five methods
# per task, evaluate, and ship `ours` as o2o_core/weights/<task>.*.
#
#   tools/results_pipeline.sh data|data-val|data-eval|data-train|train|train-ours|eval|ship|bf16|all   (repository root, venv active)
#
# Sizes are set for the 2-core development machine (see docs/RESULTS.md); override with
# the environment: DATA (default data), RUNS (runs), STEPS (train steps per run; several
# values, e.g. "60 120", train every run to the first, then resume every run to the next, so
# all methods always have equal steps when the time runs out),
# EVAL_TRIALS / TRAIN_TRIALS_<TASK>, WORKERS (datagen processes), PARALLEL (concurrent trainings).
set -euo pipefail
cd "$(dirname "$0")/.."

DATA=${DATA:-data}
RUNS=${RUNS:-runs}
# The tables are computed on EVAL_DATA: its own seed, so it shares no scene with the
# validation subset that training logs (DATA/<task>/train_cat_test_shape).  With
# EVAL_DATA=DATA the tables use the validation data's splits, as before.
EVAL_DATA=${EVAL_DATA:-data-eval}
EVAL_SEED=${EVAL_SEED:-2}
STEPS=${STEPS:-"60 120"}
WORKERS=${WORKERS:-2}
PARALLEL=${PARALLEL:-2}
EVAL_TRIALS=${EVAL_TRIALS:-200}
TASKS=${TASKS:-"placement fitting pushing stacking"}
METHODS=${METHODS:-"ours b-posnor b-bbox b-3branch ablated"}
POINTS="--points 1024 --object-points 256"          # the small preset's n; objects subsampled to m=128

train_trials() {  # labelled training trials per task (low positive rates get more)
  case "$1" in
    pushing) echo "${TRAIN_TRIALS_PUSHING:-3000}" ;;
    stacking) echo "${TRAIN_TRIALS_STACKING:-20000}" ;;   # ~100 trials/s: cheap to get more positives
    fitting) echo "${TRAIN_TRIALS_FITTING:-2000}" ;;
    *) echo "${TRAIN_TRIALS_OTHER:-1500}" ;;
  esac
}

val_size() {  # the validation splits under DATA (training logs AP on 128 of their trials)
  case "$1" in
    pushing|stacking) echo "--trials 400 --target-positives 40 --max-trials 800" ;;
    *) echo "--trials $EVAL_TRIALS --target-positives 24 --max-trials $((EVAL_TRIALS * 2))" ;;
  esac
}

eval_size() {  # the evaluation splits under EVAL_DATA: >= ~80-100 positives where the cap allows
  case "$1" in
    placement) echo "--trials 400" ;;
    fitting) echo "--trials 600 --target-positives 100 --max-trials 1200" ;;
    pushing) echo "--trials 1000 --target-positives 80 --max-trials 2400" ;;
    stacking) echo "--trials 1200 --target-positives 100 --max-trials 2000" ;;
  esac
}

stage_data_val() {
  for task in $TASKS; do
    for split in train_cat_test_shape test_cat; do
      o2o datagen --task "$task" --split "$split" $(val_size "$task") --out "$DATA" --workers "$WORKERS" \
        --seed 1 --trials-per-scene 10 --trials-per-shard 50 $POINTS --no-progress
    done
  done
}

stage_data_eval() {
  for task in $TASKS; do
    for split in train_cat_test_shape test_cat; do
      o2o datagen --task "$task" --split "$split" $(eval_size "$task") --out "$EVAL_DATA" --workers "$WORKERS" \
        --seed "$EVAL_SEED" --trials-per-scene 10 --trials-per-shard 50 $POINTS --no-progress
    done
  done
}

stage_data_train() {
  for task in $TASKS; do
    o2o datagen --task "$task" --split train_cat_train_shape --trials "$(train_trials "$task")" --out "$DATA" \
      --workers "$WORKERS" --seed 0 --trials-per-scene 20 --trials-per-shard 50 $POINTS --no-progress
  done
}

EVERY=${EVERY:-20}       # checkpoint + validation interval (steps)

train_one() {  # task method steps
  local out="$RUNS/$1-$2"
  local resume=""
  [ -f "$out/train_state.pt" ] && resume="--resume"
  o2o train --task "$1" --method "$2" --data "$DATA" --out "$out" --steps "$3" --threads 1 \
    --checkpoint-every "$EVERY" --val-every "$EVERY" --val-size 128 --log-every 5 \
    --no-progress $resume >> "$RUNS/logs/train-$1-$2.log" 2>&1
}

stage_train() {
  mkdir -p "$RUNS/logs"
  for steps in $STEPS; do
    local running=0
    for task in $TASKS; do
      for method in $METHODS; do
        train_one "$task" "$method" "$steps" &
        running=$((running + 1))
        if [ "$running" -ge "$PARALLEL" ]; then wait -n || echo "a training job failed (see $RUNS/logs)" >&2; running=$((running - 1)); fi
      done
    done
    wait
    echo "all runs trained to step $steps at $(date -u +%H:%M:%S)"
  done
}

TABLE_STEP=${TABLE_STEP:-120}   # the comparison uses every method's checkpoint of this step
OURS_STEPS=${OURS_STEPS:-200}   # the shipped `ours` trains on to this step

stage_train_ours() {
  METHODS=ours STEPS="$OURS_STEPS" PARALLEL=1 stage_train
}

eval_comparison() {  # task: every method at TABLE_STEP
  local runs=() step
  step=$(printf "%07d" "$TABLE_STEP")
  for method in $METHODS; do runs+=("$RUNS/$1-$method/checkpoints/step-$step.safetensors"); done
  o2o eval --task "$1" --data "$EVAL_DATA" --runs "${runs[@]}" --out "$RUNS/eval$TABLE_STEP/$1.json" \
    --threads 1 --no-progress > "$RUNS/eval$TABLE_STEP/$1.md"
}

eval_shipped() {  # task: the shipped method at OURS_STEPS, with Fig. 5 / Fig. 6-style figures
  local ckpt
  ckpt="$RUNS/$1-ours/checkpoints/step-$(printf "%07d" "$OURS_STEPS").safetensors"
  o2o eval --task "$1" --data "$EVAL_DATA" --runs "$ckpt" --out "$RUNS/eval$OURS_STEPS-ours/$1.json" \
    --threads 1 --no-progress --figures "$RUNS/figures" --figure-count 3 > "$RUNS/eval$OURS_STEPS-ours/$1.md"
}

stage_eval() {  # PARALLEL evaluations at a time, one thread each
  mkdir -p "$RUNS/eval$TABLE_STEP" "$RUNS/eval$OURS_STEPS-ours"
  local running=0 job task
  for job in eval_comparison eval_shipped; do
    for task in $TASKS; do
      "$job" "$task" &
      running=$((running + 1))
      if [ "$running" -ge "$PARALLEL" ]; then wait -n || echo "an evaluation failed" >&2; running=$((running - 1)); fi
    done
  done
  wait
  o2o eval --from-reports "$RUNS/eval$TABLE_STEP"/*.json --markdown "$RUNS/eval$TABLE_STEP/comparison.md"
  o2o eval --from-reports "$RUNS/eval$TABLE_STEP"/*.json --ablation --markdown "$RUNS/eval$TABLE_STEP/ablation.md"
}

stage_ship() {
  for task in $TASKS; do
    python -m o2o_core.training.ship --run "$RUNS/$task-ours/checkpoints/step-$(printf "%07d" "$OURS_STEPS").safetensors" \
      --report "$RUNS/eval$OURS_STEPS-ours/$task.json" \
      --dest o2o_core/weights
  done
}

stage_bf16() {  # the bf16 inference path's AP change against fp32, with the shipped weights
  python -m o2o_core.inference.bf16_check --data "$EVAL_DATA" --max-trials 150 --out "$RUNS/bf16_check.json"
}

case "${1:-all}" in
  data) stage_data_val; stage_data_train; stage_data_eval ;;
  data-val) stage_data_val ;;
  data-eval) stage_data_eval ;;
  data-train) stage_data_train ;;
  train) stage_train ;;
  train-ours) stage_train_ours ;;
  eval) stage_eval ;;
  ship) stage_ship ;;
  bf16) stage_bf16 ;;
  all) stage_data_val; stage_data_train; stage_data_eval; stage_train; stage_train_ours; stage_eval; stage_ship; stage_bf16 ;;
  *) echo "usage: $0 data|data-val|data-eval|data-train|train|train-ours|eval|ship|bf16|all" >&2; exit 2 ;;
esac
