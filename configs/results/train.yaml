# o2o train recipe of tools/results_pipeline.sh (every method, every task):
#   o2o train --task TASK --method METHOD --data data --out runs/TASK-METHOD \
#             --steps N --threads T --config configs/results/train.yaml
# No val-size: every validation scores the whole validation split (its bootstrap AP error
# goes into log.csv as val_ap_se, for the stopping rule).
queries: 4              # GROUPS_Q: trials per scanned scene in a batch
checkpoint-every: 250   # EVERY
val-every: 250          # EVERY
log-every: 50
