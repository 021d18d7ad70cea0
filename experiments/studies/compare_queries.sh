#!/usr/bin/env bash
# Does grouped training (--queries 4) learn as well per CPU-second as one query per sample?
# Trains placement/ours both ways at once (one thread each, so both share the machine
# alike) on the first SHARDS shards of DATA/placement/train_cat_train_shape for BUDGET
# seconds, validates on DATA/placement/train_cat_test_shape, and compares validation AP at
# equal training seconds (python -m experiments.studies.curve_compare). Shards are hard-linked.
# DATA and RUNS: the results run's (experiments/recipe.yaml, with the environment's overrides).
set -u
cd "$(dirname "$0")/../.."
eval "$(.venv/bin/python -m experiments.recipe shell)"
SNAP=${SNAP:-$RUNS/q-compare/data}
OUT=${OUT:-$RUNS/q-compare}
BUDGET=${BUDGET:-1200}
mkdir -p $SNAP/placement/train_cat_train_shape
for f in $(ls $DATA/placement/train_cat_train_shape/shard-*.h5 | head -${SHARDS:-60}); do ln -f $f $SNAP/placement/train_cat_train_shape/; done
# (no manifest: it would list the shards left out; training reads the shards themselves)
mkdir -p $SNAP/placement/train_cat_test_shape
for f in $DATA/placement/train_cat_test_shape/shard-*.h5; do ln -f $f $SNAP/placement/train_cat_test_shape/; done
cp $DATA/placement/train_cat_test_shape/manifest.json $SNAP/placement/train_cat_test_shape/
ls $SNAP/placement/train_cat_train_shape | wc -l
for q in 1 4; do
  timeout $BUDGET .venv/bin/o2o train --task placement --data $SNAP --out $OUT/q$q --queries $q --threads 1 \
    --steps 100000 --val-every 25 --val-size 400 --log-every 25 --checkpoint-every 0 --no-progress --no-tensorboard \
    > $OUT/q$q.log 2>&1 &
done
wait
.venv/bin/python -m experiments.studies.curve_compare $OUT/q1 $OUT/q4 --labels "one query per sample (32 scans x 1)" "grouped (8 scans x 4 queries)" --out $OUT/grouped_vs_single.png --json $OUT/compare.json
