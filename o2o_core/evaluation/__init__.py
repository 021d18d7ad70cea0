"""Evaluation (``o2o eval``) of trained runs and the results run's reports.

Modules: report (``o2o eval``'s JSON reports and the paper-style Markdown tables), figures
(heatmaps like the paper's Fig. 5 and the size/rotation sensitivity figure like Fig. 6),
bf16_check (the Predictor's bf16 path against fp32: AP on labelled trials), records (the
results run's small records), summary (``docs/results/summary.json``), results_tables
(docs/RESULTS.md's tables), curves_plot (learning-curve figures), run_status (where a
results run stands), results_page (docs/RESULTS.md, rendered whole).

The paper's metrics (F-score, AP) are :mod:`o2o_core.metrics` and the trial scorer is
:mod:`o2o_core.scoring`, both shared with training-time validation.  Layering
(docs/architecture.md): evaluation may import :mod:`o2o_core.training` (run logs, the
convergence rule); training never imports evaluation.
"""
