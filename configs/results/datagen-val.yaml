# o2o datagen recipe of tools/results_pipeline.sh, stage data-val: the validation split that
# training logs AP on, generated until 500 positives (VAL_POSITIVES) or its trial cap.
#   o2o datagen --task TASK --split train_cat_test_shape --out data \
#               --trials N --target-positives 500 --max-trials M --config configs/results/datagen-val.yaml
seed: 1
workers: 2              # WORKERS
trials-per-scene: 10
trials-per-shard: 100
points: 1024            # the small preset's n
object-points: 256      # objects subsampled to m=128 at training time
