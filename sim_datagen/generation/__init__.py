"""Resumable, parallel generation of trial shards.

    from sim_datagen.generation import GenerationConfig, generate
    manifest = generate(GenerationConfig(task="placement", split="train_cat_train_shape",
                                         trials=1000, out="data", workers=2), backend="local")

Pieces: plan.py (shards and their seeds), scenes.py (one scene: build, scan once, sample
its trials), shard_worker.py (the one shard function every backend runs), backends.py
(local processes, Ray tasks), driver.py (resume, manifest, progress), amortisation.py
(snapshot vs rebuild measurement), audit.py (``o2o audit``: fast labels vs a slow,
reference-faithful re-simulation) and audit_report.py (its Markdown tables), pilot.py
(``o2o datagen --dry-run`` estimates).
"""

from .backends import WorkerDied, ray_isolation_problem
from .driver import BACKENDS, generate
from .plan import GENERATOR_VERSION, GenerationConfig, ShardTask, plan_shards, shard_seed
from .shard_worker import run_shard

__all__ = ["GenerationConfig", "generate", "run_shard", "plan_shards", "shard_seed", "ShardTask",
           "WorkerDied", "BACKENDS", "GENERATOR_VERSION", "ray_isolation_problem"]
