# The results run behind docs/RESULTS.md: every number of its recipe, once.
#
# Read by experiments/recipe.py alone (experiments/pipeline.sh evals
# `python -m experiments.recipe shell`; run_status and results_page take their defaults from
# it).  The environment overrides what is marked so (experiments/pipeline.sh's header lists
# the variables); a per-task override is NAME_<TASK>, e.g. TRAIN_POSITIVES_PUSHING=20000.
# Sized for a 2-core CPU machine and a budget of about 40 machine-hours.

# The order the run does the tasks in, and its methods (ours first: the others train to the
# step ours stops at).
tasks: [placement, stacking, fitting, pushing]
methods: [ours, b-posnor, b-bbox, b-3branch, ablated]

# Where the run keeps its data and runs, under ${O2O_CACHE:-~/.cache/o2o-afford}
# (env DATA, EVAL_DATA, RUNS override each; a relative one is relative to the repository
# root, where the pipeline runs).  Each holds <task>/<split>/ (o2o datagen) or <task>-<method>/ (o2o train).
directories:
  data: data              # the training split and the validation split
  eval_data: data-eval    # the two evaluation splits
  runs: runs              # runs, their logs, runs/eval/ (the reports)

# Points per scan and per acting object stored by o2o datagen (the small preset's n;
# the network subsamples objects to m = 128).
points: {scene: 1024, object: 256}

# Positives each split is generated to (a bare number: every task; a task name: its
# exception).  Validation: scored whole at every validation, so that one evaluation's
# bootstrap AP error (log.csv val_ap_se) is small enough for the stopping rule's slope test
# (docs/convergence.md).  Pushing's evaluation splits and then its training split are
# shrunk first: its trials are the slowest to simulate and the rarest to succeed, and the
# whole run at the defaults was estimated above the budget (docs/PERFORMANCE.md, "Data
# generation at the defaults").  Env: TRAIN_POSITIVES, EVAL_POSITIVES, VAL_POSITIVES.
positives:
  training: {default: 20000, pushing: 10000}
  evaluation: {default: 1000, pushing: 500}
  validation: {default: 500}

# Positive rate of each task's training split: sizes the first wave of trials,
# ceil(positives / rate / 100) * 100.
expected_positive_rate: {placement: 0.45, stacking: 0.22, fitting: 0.12, pushing: 0.085}

# A split short of its positives stops at this many first waves (env CAP_FACTOR).  Pushing:
# 7, since its test_cat split (unseen categories) succeeds at only ~1.5 %, so 500 positives
# take ~33 000 trials, 5.7 first waves; a split that reaches its positives stops there, so
# a higher cap costs nothing where it is not needed.
cap_factor: {default: 3, pushing: 7}

# o2o datagen: seeds per split use (validation independent of evaluation), trials per
# scene, trials per shard, worker processes (env WORKERS; changes neither shards nor plan).
datagen:
  seeds: {training: 0, validation: 1, evaluation: 2}
  trials_per_scene: {training: 20, validation: 10, evaluation: 10}
  trials_per_shard: 100
  workers: 2

# o2o train: ours to convergence (the slope test of o2o_core.training.convergence between
# min_steps and max_steps), the others to ours' step.  every: checkpoint + validation
# interval; queries: --queries, queries per scan in a batch (env GROUPS_Q); threads: ours'
# torch threads, the run's setting that every checkpoint.json records (every other method
# trains with 1); parallel: trainings at a time (env PARALLEL).
# With o2o train's default cosine schedule a run has a fixed budget (docs/convergence.md):
# ours then trains min_steps steps, the rate annealed over them, and stops there; the
# slope test steers only runs on the step schedule (every run on record).  Which recipe the
# next table uses is decided by the recipe A/B below.
training:
  min_steps: 5000
  max_steps: 40000
  every: 250
  log_every: 50
  queries: 4
  threads: 1
  parallel: 2

# o2o eval: torch threads, and the evaluation figures of each method (examples per figure).
evaluation:
  threads: 2
  figure_count: 3

# The methods the budget cut, per task: neither trained to the table step nor evaluated
# (env METHODS_CUT="task=m+m,...", "" for none).  Pushing's four other methods trained to
# the table step (their log.csv are on record), but their checkpoints were lost with the
# work tree before their evaluation, and making pushing's splits and the four runs again
# would have taken the run past its budget; so pushing's tables hold ours alone.
cut:
  pushing: [b-posnor, b-bbox, b-3branch, ablated]

# The training recipe's A/B (python -m experiments.recipe_ab; docs/training.md): each arm
# trains ours with these `o2o train` flags on the same data for the same fixed step budget
# and seeds, into RUNS/recipe-ab/<task>-<arm>-s<seed>, and is judged against the reference
# arm by a paired bootstrap on the held-out shapes of the evaluation data (never test_cat).
# `before` is the recipe of the runs on record; `now` every change at once.  An arm whose
# pooled AP margin is under second_seed_below points with one seed asks for a second seed.
recipe_ab:
  steps: 4000
  every: 250
  seeds: [0]
  second_seed_below: 2.0
  reference: before
  arms:
    before: [--sampler, category-balanced, --lr-schedule, step, --ema-decay, "0"]
    natural: [--sampler, natural, --lr-schedule, step, --ema-decay, "0"]
    cosine-ema: [--sampler, category-balanced, --lr-schedule, cosine, --ema-decay, "0.999"]
    ball: [--sampler, category-balanced, --lr-schedule, step, --ema-decay, "0", --preset, small-ball]
    now: [--sampler, natural, --lr-schedule, cosine, --ema-decay, "0.999"]
  # Arms made without training from another arm's finished run: its final checkpoint with
  # the BatchNorm statistics recomputed over the batches of its last `batches` steps. That
  # is exactly the run with `--bn-recompute batches` (the flag never changes training).
  bn_arms:
    now-bn: {from: now, batches: 100}
