#!/usr/bin/env bash
# The run behind docs/RESULTS.md: simulate the data of every task, train `ours` to
# convergence and the four other methods for the same number of steps, evaluate, and ship
# `ours` as o2o_core/weights/<task>.*.  Every stage is resumable: rerun the same command
# and it keeps what is finished (shards, checkpoints, reports) and does the rest.
#
#   experiments/pipeline.sh STAGE [TASK...]      (repository root, venv active)
#
# STAGE: data (val + eval + train splits) | data-val | data-eval | data-train | data-ready |
#        train-ours | train-others | eval | score-shipped | ship | records | status | tables | summary |
#        figures | page | run | restore | rebuild | all (default).  `status` prints where the run stands and
#        changes nothing (experiments/run_status.py).  `data-ready TASK` exits 0 when
#        every split of TASK is finished.  `all` does everything one stage after the other;
#        `run` generates data and trains at once (each task's `ours` starts once its data is
#        ready) and leaves shipping to `ship TASK`.  `restore TASK` picks a run up again after
#        its data/ and runs/ were lost: it puts the task's evaluation report and ours' log.csv
#        back from RECORDS and compares the splits generated and runs trained since with their records
#        (experiments/restore.py; docs/RESULTS.md, "Commands").  `rebuild TASK` does
#        the whole way back: the splits again, `restore`, the other methods the restored
#        report lacks at the table step trained again, `restore` once more (the runs against
#        their records), `eval` and `records`.  `score-shipped TASK` scores the weights shipped now
#        on TASK's evaluation splits (what `ship` compares ours with; also without ours' run).
# TASKs default to all four, in the order the run does them.
#
# `records` copies the run's small files of each TASK (split manifests, log.csv and
# checkpoint.json of every run, the evaluation reports; never shards or weights) into
# RECORDS (experiments/records, committed; experiments/records_io.py).  `tables`
# builds everything docs/RESULTS.md shows from RECORDS alone: the Markdown tables
# (docs/results/tables.md), `summary` (docs/results/summary.json), `figures`
# (docs/results/<task>-learning-curves.png) and `page` (docs/RESULTS.md, rendered whole from
# docs/RESULTS.template.md; experiments/results_page.py); plus the paper-style
# tables of RUNS/eval.
#
# Every number of the run (targets, rates, caps, seeds, points, step budgets, cuts,
# parallelism, directories) is in experiments/recipe.yaml, once; this script evals
# `python -m experiments.recipe shell`, which applies the environment's overrides:
#   DATA, EVAL_DATA, RUNS (default ${O2O_CACHE:-~/.cache/o2o-afford}/data, data-eval, runs;
#   `status` prints where they are), WORKERS (datagen processes), TRAIN_POSITIVES,
#   EVAL_POSITIVES (per evaluation split), VAL_POSITIVES (the validation split, scored whole at
#   every validation), CAP_FACTOR (a split whose positives fall short stops at this many times
#   its first wave of trials), each also per task as NAME_<TASK> (e.g. TRAIN_POSITIVES_PUSHING),
#   MIN_STEPS, MAX_STEPS, EVERY (checkpoint + validation interval), GROUPS_Q (queries per scan
#   in a batch), PARALLEL (trainings at a time, one thread each), THREADS (ours' torch threads:
#   the run's setting, which every checkpoint.json records), METHODS_OTHER, METHODS_CUT (the
#   methods the budget cut, neither trained by train-others nor evaluated, "task=m+m,...";
#   "" for none).  A rerun with more positives (TRAIN_POSITIVES_PUSHING, ...) extends a split.
# Not in the recipe, since they name this checkout's tools and outputs: O2O (the o2o
# command), PY (python), RECORDS (experiments/records), RESULTS_DIR (docs/results: tables,
# summary, figures), PAGE (docs/RESULTS.md), WEIGHTS_DIR (o2o_core/weights: where `ship` puts ours).
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PY:-python}                               # the venv's python (PY=.venv/bin/python without an active venv)
O2O=${O2O:-o2o}
RECORDS=${RECORDS:-experiments/records}
RESULTS_DIR=${RESULTS_DIR:-docs/results}
PAGE=${PAGE:-docs/RESULTS.md}
WEIGHTS_DIR=${WEIGHTS_DIR:-o2o_core/weights}     # where `ship` puts ours
recipe=$($PY -m experiments.recipe shell) || { echo "experiments/recipe.yaml: not read (above)" >&2; exit 2; }
eval "$recipe"

upper() { echo "$1" | tr '[:lower:]' '[:upper:]'; }

split_size() {  # split_size training|evaluation|validation task -> "--trials N --target-positives P --max-trials M"
  local name="SIZE_$(upper "$1")_$(upper "$2")"
  echo "${!name}"
}

datagen() {  # datagen task split out seed per_scene extra...
  local task="$1" split="$2" out="$3" seed="$4" per_scene="$5"
  shift 5
  echo "[$(date -u +%H:%M:%S)] datagen $task/$split -> $out (seed $seed) $*"
  $O2O datagen --task "$task" --split "$split" --out "$out" --workers "$WORKERS" --seed "$seed" \
    --trials-per-scene "$per_scene" --trials-per-shard "$TRIALS_PER_SHARD" $POINTS --no-progress "$@"
}

stage_data_val() {  # the validation split training logs AP on, sized by its positives
  datagen "$1" train_cat_test_shape "$DATA" "$SEED_VALIDATION" "$PER_SCENE_VALIDATION" $(split_size validation "$1")
}

stage_data_eval() {  # the evaluation splits (their own seed, independent of validation)
  for split in train_cat_test_shape test_cat; do
    datagen "$1" "$split" "$EVAL_DATA" "$SEED_EVALUATION" "$PER_SCENE_EVALUATION" $(split_size evaluation "$1")
  done
}

stage_data_train() {
  datagen "$1" train_cat_train_shape "$DATA" "$SEED_TRAINING" "$PER_SCENE_TRAINING" $(split_size training "$1")
}

stage_data() { stage_data_val "$1"; stage_data_eval "$1"; stage_data_train "$1"; }

split_done() {  # split_done root task split positives max_trials: reached its positives or its cap?
  # Not while o2o datagen still runs on it ("complete" false): it finishes its wave of
  # trials after the positives are reached, and a run must not train on a growing split.
  $PY -c 'import json, sys; m = json.load(open(sys.argv[1]))
sys.exit(0 if m.get("complete", True) and (m["positives"] >= int(sys.argv[2]) or m["trials"] >= int(sys.argv[3])) else 1)' \
    "$1/$2/$3/manifest.json" "$4" "$5" 2> /dev/null
}

flag_of() {  # flag_of --flag "args...": the value after --flag
  local want="$1" prev=""
  for word in $2; do [ "$prev" = "$want" ] && { echo "$word"; return; }; prev="$word"; done
}

stage_data_ready() {  # exit 0 when every split of the task is finished (positives or trial cap reached)
  local sizes split
  sizes=$(split_size validation "$1")
  split_done "$DATA" "$1" train_cat_test_shape "$(flag_of --target-positives "$sizes")" "$(flag_of --max-trials "$sizes")" || return 1
  sizes=$(split_size evaluation "$1")
  for split in train_cat_test_shape test_cat; do
    split_done "$EVAL_DATA" "$1" "$split" "$(flag_of --target-positives "$sizes")" "$(flag_of --max-trials "$sizes")" || return 1
  done
  sizes=$(split_size training "$1")
  split_done "$DATA" "$1" train_cat_train_shape "$(flag_of --target-positives "$sizes")" "$(flag_of --max-trials "$sizes")"
}

train_to() {  # train_to task method steps threads
  local out="$RUNS/$1-$2" resume=""
  mkdir -p "$RUNS/logs"
  [ -f "$out/train_state.pt" ] && resume="--resume"
  echo "[$(date -u +%H:%M:%S)] train $1/$2 to step $3"
  $O2O train --task "$1" --method "$2" --data "$DATA" --out "$out" --steps "$3" --threads "$4" \
    --queries "$GROUPS_Q" --checkpoint-every "$EVERY" --val-every "$EVERY" \
    --log-every "$LOG_EVERY" --no-progress --no-tensorboard $resume >> "$RUNS/logs/train-$1-$2.log" 2>&1
}

stage_train_ours() {  # ours, to convergence: the slope test of python -m o2o_core.training.convergence
  local steps next
  steps=$MIN_STEPS
  while true; do
    train_to "$1" ours "$steps" "$THREADS"
    next=$($PY -m o2o_core.training.convergence "$RUNS/$1-ours/log.csv" --min-steps "$MIN_STEPS" \
           --max-steps "$MAX_STEPS" --next)
    case "$next" in converged|max-steps) break ;; esac
    steps=$next
  done
}

ours_steps() {  # the step ours stopped at
  $PY -m o2o_core.training.convergence "$RUNS/$1-ours/log.csv" --last-step
}

methods_other() {  # methods_other task: METHODS_OTHER less the methods METHODS_CUT cuts for the task
  local cut="" entry method out=""
  for entry in ${METHODS_CUT//,/ }; do
    if [ "${entry%%=*}" = "$1" ]; then cut="+${entry#*=}+"; fi
  done
  for method in $METHODS_OTHER; do
    case "$cut" in *"+$method+"*) ;; *) out="${out:+$out }$method" ;; esac
  done
  echo "$out"
}

stage_train_others() {  # the other methods, each to ours' step count, PARALLEL at a time
  local steps running=0
  steps=$(ours_steps "$1")
  for method in $(methods_other "$1"); do
    train_to "$1" "$method" "$steps" 1 &
    running=$((running + 1))
    if [ "$running" -ge "$PARALLEL" ]; then wait -n || echo "a training job failed (see $RUNS/logs)" >&2; running=$((running - 1)); fi
  done
  wait
}

stage_eval() {  # every method at ours' final step; the shipped model's figures
  # A method the task's earlier report already scored (same weights, same trials) is not
  # scored again (o2o eval --reuse), so the report can grow one method at a time; with
  # --carry-over the report's methods at the table step without a checkpoint now (lost
  # with runs/, see `restore`) keep their scores where the trials are the same.
  local step runs=() reuse=()
  step=$(printf "%07d" "$(ours_steps "$1")")
  mkdir -p "$RUNS/eval"
  for method in ours $(methods_other "$1"); do
    [ -f "$RUNS/$1-$method/checkpoints/step-$step.safetensors" ] && runs+=("$RUNS/$1-$method/checkpoints/step-$step.safetensors")
  done
  [ -f "$RUNS/eval/$1.json" ] && reuse=(--reuse "$RUNS/eval/$1.json" --carry-over "$((10#$step))")
  if [ "${#runs[@]}" -eq 0 ]; then
    echo "no checkpoint of $1 at step $((10#$step)) under $RUNS: nothing to evaluate" >&2
    return 0
  fi
  $O2O eval --task "$1" --data "$EVAL_DATA" --runs "${runs[@]}" --out "$RUNS/eval/$1.json" "${reuse[@]}" \
    --threads "$EVAL_THREADS" --no-progress --figures "$RUNS/figures" --figure-count "$FIGURE_COUNT" > "$RUNS/eval/$1.md"
}

score_shipped() {  # score_shipped task sha12: a copy of the weights shipped now, scored on the
  # task's evaluation splits once per sha256 (RUNS/eval/shipped/TASK-SHA12.json; `records` keeps it)
  local copy="$RUNS/shipped-before/$1-$2" out="$RUNS/eval/shipped/$1-$2.json"
  [ -f "$out" ] && return 0
  mkdir -p "$RUNS/eval/shipped"
  $PY -c 'import sys; from experiments.ship import copy_shipped; copy_shipped(*sys.argv[1:])' \
    "$1" "$WEIGHTS_DIR" "$copy"
  $O2O eval --task "$1" --data "$EVAL_DATA" --runs "$copy/$1.safetensors" --out "$out" \
    --threads "$EVAL_THREADS" --no-progress > "$RUNS/eval/shipped/$1-$2.md"
}

stage_score_shipped() {  # the weights WEIGHTS_DIR ships for the task, scored on this run's evaluation
  # splits (needs no run of ours: after runs/ was lost, this shows what `ship` compared against)
  local sha
  sha=$($PY -m experiments.ship --print-shipped "$1" --dest "$WEIGHTS_DIR" | cut -c1-12)
  if [ -z "$sha" ]; then echo "$1: no weights shipped in $WEIGHTS_DIR" >&2; return 1; fi
  score_shipped "$1" "$sha"
}

stage_ship() {  # ours at its final step -> $WEIGHTS_DIR, only where it beats the weights shipped now
  # Those are copied and scored on the same evaluation splits first (score_shipped);
  # experiments/ship.py refuses a run that does not have the higher AP on both
  # splits, and changes nothing then.
  local run sha scored=()
  run="$RUNS/$1-ours/checkpoints/step-$(printf "%07d" "$(ours_steps "$1")").safetensors"
  sha=$($PY -m experiments.ship --run "$run" --dest "$WEIGHTS_DIR" --print-shipped-to-beat | cut -c1-12)
  if [ -n "$sha" ]; then
    score_shipped "$1" "$sha"
    scored=(--shipped-report "$RUNS/eval/shipped/$1-$sha.json")
  fi
  $PY -m experiments.ship --run "$run" --report "$RUNS/eval/$1.json" "${scored[@]}" --dest "$WEIGHTS_DIR"
}

stage_restore() {  # after data/ and runs/ were lost: RECORDS' report and ours' log.csv back into RUNS
  # (nothing that exists is overwritten); then every split generated and every run trained
  # since against its record (rerun it after train-others to check the runs trained again)
  $PY -m experiments.restore --records "$RECORDS" --runs "$RUNS" --data "$DATA" \
    --eval-data "$EVAL_DATA" --check-data --check-runs "$1"
}

stage_rebuild() {  # after data/ and runs/ were lost: back to where RECORDS stand, then on
  local missing
  stage_data "$1"
  stage_restore "$1" || { echo "a split of $1 differs from its record: not training on it" >&2; return 1; }
  missing=$($PY -m experiments.restore --runs "$RUNS" --to-train "$(methods_other "$1")" "$1")
  echo "[$(date -u +%H:%M:%S)] $1: to train again: ${missing:-none}"
  METHODS_OTHER="$missing" stage_train_others "$1"
  stage_restore "$1" || echo "warning: a run of $1 trained again differs from its record (above)" >&2
  stage_eval "$1"
  stage_records "$1"
}

stage_records() {  # the task's small files -> RECORDS (idempotent)
  $PY -m experiments.records_io --data "$DATA" --eval-data "$EVAL_DATA" --runs "$RUNS" \
    --out "$RECORDS" "$1"
}

records_or_warn() {  # inside `all`: a failed copy must not stop the run
  stage_records "$1" || echo "warning: records of $1 not copied to $RECORDS" >&2
}

ship_or_warn() {  # inside `all`: ours not beating the shipped weights must not stop the run
  stage_ship "$1" || echo "warning: $1's ours not shipped (see above); the weights shipped before stay" >&2
}

stage_status() {  # where the run stands: splits against their targets, runs and their verdicts
  $PY -m experiments.run_status --data "$DATA" --eval-data "$EVAL_DATA" --runs "$RUNS" \
    --train-positives "$TARGETS_TRAINING" --eval-positives "$TARGETS_EVALUATION" --val-positives "$TARGETS_VALIDATION" \
    --min-steps "$MIN_STEPS" --max-steps "$MAX_STEPS" --cut "$METHODS_CUT" "$1"
}

stage_summary() {
  $PY -m experiments.summary --records "$RECORDS" --out "$RESULTS_DIR/summary.json"
}

stage_figures() {
  $PY -m experiments.curves_plot --records "$RECORDS" --out "$RESULTS_DIR"
}

stage_page() {  # docs/RESULTS.md from docs/RESULTS.template.md, RECORDS and the shipped weights' JSON
  $PY -m experiments.results_page --records "$RECORDS" --results-dir "$RESULTS_DIR" --out "$PAGE" \
    --train-positives "$TARGETS_TRAINING" --eval-positives "$TARGETS_EVALUATION" \
    --min-steps "$MIN_STEPS" --max-steps "$MAX_STEPS" --cut "$METHODS_CUT"
}

stage_tables() {
  if compgen -G "$RUNS/eval/*.json" > /dev/null; then
    $O2O eval --from-reports "$RUNS"/eval/*.json --markdown "$RUNS/eval/comparison.md"
    $O2O eval --from-reports "$RUNS"/eval/*.json --ablation --markdown "$RUNS/eval/ablation.md"
  fi
  mkdir -p "$RESULTS_DIR"
  $PY -m experiments.results_tables --records "$RECORDS" > "$RESULTS_DIR/tables.md"
  stage_summary
  stage_figures
  stage_page
}

stage_run() {  # data and training at once (tasks in order): the data of every task in the
  # background; each task's ours, evaluation and records as soon as its data is ready;
  # then the other methods, their evaluation, the records and the tables.  Shipping stays a
  # separate step (`ship TASK`, after checking the weights).  Resumable like every stage.
  mkdir -p "$RUNS/logs"
  (for task in $tasks; do stage_data "$task"; done) >> "$RUNS/logs/run-data.log" 2>&1 &
  local data_job=$! task
  for task in $tasks; do
    until stage_data_ready "$task"; do
      if ! kill -0 "$data_job" 2> /dev/null; then
        stage_data_ready "$task" && break
        echo "the data of $task is not finished and the data job has ended (see $RUNS/logs/run-data.log)" >&2
        return 1
      fi
      sleep 60
    done
    echo "[$(date -u +%H:%M:%S)] data of $task ready"
    stage_train_ours "$task"; stage_eval "$task"; records_or_warn "$task"
  done
  wait "$data_job"
  for task in $tasks; do stage_train_others "$task"; stage_eval "$task"; records_or_warn "$task"; done
  stage_tables
}

main() {  # the whole dispatch in one function, called on the script's last line: bash has
  # then read every line before a stage starts, so editing this file while a long stage runs
  # cannot change what the running one does next
  local stage="${1:-all}" fn
  shift || true
  tasks="${*:-$ALL_TASKS}"
  case "$stage" in
    data|data-val|data-eval|data-train|data-ready|train-ours|train-others|eval|score-shipped|ship|records|status|restore|rebuild)
      fn="stage_${stage//-/_}"
      [ "$stage" = status ] && printf 'data       %s\neval data  %s\nruns       %s\nrecords    %s\n' \
        "$DATA" "$EVAL_DATA" "$RUNS" "$RECORDS"
      for task in $tasks; do "$fn" "$task"; done ;;
    tables|summary|figures|page|run) "stage_$stage" ;;
    all)
      # users gain even if the run is cut short: each task's data and `ours` first; the
      # records follow each step, so that what is finished can be committed at once
      for task in $tasks; do stage_data "$task"; records_or_warn "$task"; done
      for task in $tasks; do stage_train_ours "$task"; stage_eval "$task"; records_or_warn "$task"; ship_or_warn "$task"; done
      for task in $tasks; do stage_train_others "$task"; stage_eval "$task"; done
      for task in $tasks; do stage_records "$task"; done
      stage_tables ;;
    *) echo "usage: $0 data|data-val|data-eval|data-train|train-ours|train-others|eval|score-shipped|ship|records|status|data-ready|restore|rebuild|tables|summary|figures|page|run|all [TASK...]" >&2; exit 2 ;;
  esac
}

main "$@"; exit $?
