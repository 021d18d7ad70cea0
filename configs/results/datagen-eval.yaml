# o2o datagen recipe of tools/results_pipeline.sh, stage data-eval: both evaluation splits
# (seed 2, independent of validation).
#   o2o datagen --task TASK --split train_cat_test_shape|test_cat --out data-eval \
#               --trials N --target-positives P --max-trials M --config configs/results/datagen-eval.yaml
seed: 2
workers: 2              # WORKERS
trials-per-scene: 10
trials-per-shard: 100
points: 1024            # the small preset's n
object-points: 256      # objects subsampled to m=128 at training time
