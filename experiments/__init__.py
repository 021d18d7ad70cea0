"""The paper-scale results run behind docs/RESULTS.md: its recipe, pipeline, records and renderers.

Not part of the installed library (setup.py installs o2o_core, sim_datagen and
o2o_afford_ros only): run it from the repository root, ``python -m experiments.<module>``
or ``experiments/pipeline.sh STAGE [TASK...]``.  It imports the library; the library never
imports it (tests/test_layering.py).

- ``recipe.yaml`` / ``recipe.py``: every per-task number of the run, once;
- ``pipeline.sh``: the run's stages (data, training, evaluation, shipping, records, page);
- ``records/``: the run's small files, committed; ``records_io``: their layout, reader and copy;
- ``run_status``, ``restore``, ``ship``: where the run stands, picking it up again, shipping ours;
- ``summary``, ``results_tables``, ``curves_plot``, ``results_page``, ``planner_report``,
  ``reference_protocol``: docs/results/summary.json, the tables, figures and docs/RESULTS.md;
- ``studies/``: one-off studies of the run and of the generator (convergence rules, query
  counts, trial profiling, fitting's close margin, stacking's support rule, learning curves).
"""
