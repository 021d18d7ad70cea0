# o2o train recipe of tools/results_pipeline.sh (every method, every task):
#   o2o train --task TASK --method METHOD --data data --out runs/TASK-METHOD \
#             --steps N --threads T --config configs/results/train.yaml
queries: 4              # GROUPS_Q: trials per scanned scene in a batch
checkpoint-every: 250   # EVERY
val-every: 250          # EVERY
val-size: 1000
log-every: 50
