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
# Defaults are this repository's published run (docs/RESULTS.md), sized for a 2-core CPU
# machine; override with the environment:
#   DATA (data), EVAL_DATA (data-eval), RUNS (runs), WORKERS (2, datagen processes),
#   TRAIN_POSITIVES (20000, pushing 10000; TRAIN_POSITIVES_<TASK> per task), EVAL_POSITIVES
#   (per evaluation split: 1000, pushing 500; EVAL_POSITIVES_<TASK>), VAL_POSITIVES (the
#   validation split, scored whole at every validation: 500; VAL_POSITIVES_<TASK>),
#   CAP_FACTOR (3, pushing 7: a split whose positives fall short stops at
#   this many times its first wave of trials; CAP_FACTOR_<TASK> per task),
#   MIN_STEPS (5000), MAX_STEPS (40000), GROUPS_Q (queries per scan in a batch, 4),
#   PARALLEL (2 trainings at a time, one thread each), THREADS (1, ours' torch threads: the
#   run's setting, which every checkpoint.json records), METHODS_CUT (the methods the budget
#   cut, neither trained by train-others nor evaluated; default
#   "pushing=b-posnor+b-bbox+b-3branch+ablated", "" for none), O2O (the o2o command), PY (python),
#   RECORDS (experiments/records), RESULTS_DIR (docs/results: tables, summary, figures),
#   PAGE (docs/RESULTS.md), WEIGHTS_DIR (o2o_core/weights: where `ship` puts ours).
# The same recipes as --config files: configs/results/ (configs/README.md; a test keeps them equal).
set -euo pipefail
cd "$(dirname "$0")/.."

DATA=${DATA:-data}
EVAL_DATA=${EVAL_DATA:-data-eval}
RUNS=${RUNS:-runs}
WORKERS=${WORKERS:-2}
PARALLEL=${PARALLEL:-2}
PY=${PY:-python}                               # the venv's python (PY=.venv/bin/python without an active venv)
O2O=${O2O:-o2o}
RECORDS=${RECORDS:-experiments/records}
RESULTS_DIR=${RESULTS_DIR:-docs/results}
PAGE=${PAGE:-docs/RESULTS.md}
WEIGHTS_DIR=${WEIGHTS_DIR:-o2o_core/weights}     # where `ship` puts ours
ALL_TASKS="placement stacking fitting pushing"
METHODS_OTHER=${METHODS_OTHER:-"b-posnor b-bbox b-3branch ablated"}
# The budget's last cut, the baselines of fewer tasks (experiments/run_status.py
# CUT_METHODS; a test keeps them equal): pushing's four other methods.  They trained to the
# table step (their log.csv are on record), but their checkpoints were lost with the work
# tree before their evaluation, and making pushing's splits and the four runs again would
# have taken the run past its ~40 machine-hours; so pushing's tables hold ours alone.
# METHODS_CUT="" trains and evaluates them too.
METHODS_CUT=${METHODS_CUT-"pushing=b-posnor+b-bbox+b-3branch+ablated"}
POINTS="--points 1024 --object-points 256"    # the small preset's n; objects subsampled to m=128
MIN_STEPS=${MIN_STEPS:-5000}
MAX_STEPS=${MAX_STEPS:-40000}
GROUPS_Q=${GROUPS_Q:-4}
EVERY=${EVERY:-250}                            # checkpoint + validation interval (steps)
THREADS=${THREADS:-1}                          # ours' torch threads (every other method trains with 1)

per_task() {  # per_task VAR task default: $VAR_<TASK> if set, else $VAR, else default
  local name="$1_$(echo "$2" | tr '[:lower:]' '[:upper:]')"
  local generic="$1"
  echo "${!name:-${!generic:-$3}}"
}

budget_default() {  # budget_default train|eval|val task: the positives of a split
  # 500 for every validation split, scored whole at every validation, so that one
  # evaluation's bootstrap AP error (log.csv val_ap_se) is small enough for the stopping
  # rule's slope test to resolve the learning curve (docs/convergence.md; the validation
  # splits of 1200 trials before held 93-629 positives).  20000 for every training split
  # and 1000 for every evaluation split, except pushing's:
  # at the generation and training rates measured on 2 cores (docs/PERFORMANCE.md, "Data
  # generation at the defaults"; the run's own logs) the whole run was estimated above the
  # ~40-hour budget, so it is shrunk in the agreed order: first the evaluation splits, of
  # the task whose trials are slowest and rarest (pushing) to 500 positives each, then the
  # training positives of that task to 10000.  The same targets:
  # experiments/run_status.py (TRAIN_TARGETS, EVAL_TARGETS, VAL_TARGETS; a test keeps them equal).
  # A rerun with more (TRAIN_POSITIVES_PUSHING, EVAL_POSITIVES_PUSHING) extends a split.
  case "$1:$2" in
    val:*) echo 500 ;;
    eval:pushing) echo 500 ;; eval:*) echo 1000 ;;
    train:pushing) echo 10000 ;; train:*) echo 20000 ;;
  esac
}

targets() {  # targets train|eval|val: "task=N,..." of every task, as run_status and results_page take them
  local var=EVAL_POSITIVES out="" task
  [ "$1" = train ] && var=TRAIN_POSITIVES
  [ "$1" = val ] && var=VAL_POSITIVES
  for task in $ALL_TASKS; do out="${out:+$out,}$task=$(per_task "$var" "$task" "$(budget_default "$1" "$task")")"; done
  echo "$out"
}

expected_rate() {  # positive rate of each task's training split, for the first wave's size
  case "$1" in
    placement) echo 0.45 ;; stacking) echo 0.22 ;; fitting) echo 0.12 ;; pushing) echo 0.085 ;;
  esac
}

cap_default() {  # cap_default task: a split short of its positives stops at this many first waves
  # 3, except pushing's 7: its first wave is sized by the training split's 8.5 % positive rate,
  # and its test_cat split (unseen categories) succeeds at only ~1.5 %, so 500 positives take
  # ~33 000 trials, 5.7 first waves; 7 leaves room for the rate's noise.  A split that reaches
  # its positives stops there, so a higher cap costs nothing where it is not needed.
  case "$1" in pushing) echo 7 ;; *) echo 3 ;; esac
}

trials_for() {  # trials_for task positives -> "--trials N --target-positives P --max-trials M"
  local rate positives="$2" factor
  rate=$(expected_rate "$1")
  factor=$(per_task CAP_FACTOR "$1" "$(cap_default "$1")")
  python3 -c "import math; r=$rate; p=$positives; n=math.ceil(p/r/100)*100; print(f'--trials {n} --target-positives {p} --max-trials {$factor*n}')"
}

datagen() {  # datagen task split out seed per_scene extra...
  local task="$1" split="$2" out="$3" seed="$4" per_scene="$5"
  shift 5
  echo "[$(date -u +%H:%M:%S)] datagen $task/$split -> $out (seed $seed) $*"
  $O2O datagen --task "$task" --split "$split" --out "$out" --workers "$WORKERS" --seed "$seed" \
    --trials-per-scene "$per_scene" --trials-per-shard 100 $POINTS --no-progress "$@"
}

stage_data_val() {  # the validation split training logs AP on (seed 1), sized by its positives
  datagen "$1" train_cat_test_shape "$DATA" 1 10 \
    $(trials_for "$1" "$(per_task VAL_POSITIVES "$1" "$(budget_default val "$1")")")
}

stage_data_eval() {  # the evaluation splits (seed 2, independent of validation)
  local positives
  positives=$(per_task EVAL_POSITIVES "$1" "$(budget_default eval "$1")")
  for split in train_cat_test_shape test_cat; do
    datagen "$1" "$split" "$EVAL_DATA" 2 10 $(trials_for "$1" "$positives")
  done
}

stage_data_train() {
  datagen "$1" train_cat_train_shape "$DATA" 0 20 \
    $(trials_for "$1" "$(per_task TRAIN_POSITIVES "$1" "$(budget_default train "$1")")")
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
  sizes=$(trials_for "$1" "$(per_task VAL_POSITIVES "$1" "$(budget_default val "$1")")")
  split_done "$DATA" "$1" train_cat_test_shape "$(flag_of --target-positives "$sizes")" "$(flag_of --max-trials "$sizes")" || return 1
  sizes=$(trials_for "$1" "$(per_task EVAL_POSITIVES "$1" "$(budget_default eval "$1")")")
  for split in train_cat_test_shape test_cat; do
    split_done "$EVAL_DATA" "$1" "$split" "$(flag_of --target-positives "$sizes")" "$(flag_of --max-trials "$sizes")" || return 1
  done
  sizes=$(trials_for "$1" "$(per_task TRAIN_POSITIVES "$1" "$(budget_default train "$1")")")
  split_done "$DATA" "$1" train_cat_train_shape "$(flag_of --target-positives "$sizes")" "$(flag_of --max-trials "$sizes")"
}

train_to() {  # train_to task method steps threads
  local out="$RUNS/$1-$2" resume=""
  mkdir -p "$RUNS/logs"
  [ -f "$out/train_state.pt" ] && resume="--resume"
  echo "[$(date -u +%H:%M:%S)] train $1/$2 to step $3"
  $O2O train --task "$1" --method "$2" --data "$DATA" --out "$out" --steps "$3" --threads "$4" \
    --queries "$GROUPS_Q" --checkpoint-every "$EVERY" --val-every "$EVERY" \
    --log-every 50 --no-progress --no-tensorboard $resume >> "$RUNS/logs/train-$1-$2.log" 2>&1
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
    --threads 2 --no-progress --figures "$RUNS/figures" --figure-count 3 > "$RUNS/eval/$1.md"
}

score_shipped() {  # score_shipped task sha12: a copy of the weights shipped now, scored on the
  # task's evaluation splits once per sha256 (RUNS/eval/shipped/TASK-SHA12.json; `records` keeps it)
  local copy="$RUNS/shipped-before/$1-$2" out="$RUNS/eval/shipped/$1-$2.json"
  [ -f "$out" ] && return 0
  mkdir -p "$RUNS/eval/shipped"
  $PY -c 'import sys; from experiments.ship import copy_shipped; copy_shipped(*sys.argv[1:])' \
    "$1" "$WEIGHTS_DIR" "$copy"
  $O2O eval --task "$1" --data "$EVAL_DATA" --runs "$copy/$1.safetensors" --out "$out" \
    --threads 2 --no-progress > "$RUNS/eval/shipped/$1-$2.md"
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
    --train-positives "$(targets train)" --eval-positives "$(targets eval)" --val-positives "$(targets val)" \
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
    --train-positives "$(targets train)" --eval-positives "$(targets eval)" \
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
