# o2o datagen recipe of tools/results_pipeline.sh, stage data-train: the training split.
#   o2o datagen --task TASK --split train_cat_train_shape --out data \
#               --trials N --target-positives P --max-trials M --config configs/results/datagen-train.yaml
seed: 0
workers: 2              # WORKERS
trials-per-scene: 20
trials-per-shard: 100
points: 1024            # the small preset's n
object-points: 256      # objects subsampled to m=128 at training time
