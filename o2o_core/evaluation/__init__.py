"""Evaluation (``o2o eval``) of trained runs.

Modules: report (``o2o eval``'s JSON reports and the paper-style Markdown tables), figures
(heatmaps like the paper's Fig. 5 and the size/rotation sensitivity figure like Fig. 6),
by_category (AP per scene / acting-object category, stacking's query records), rate_metrics
(ROC-AUC and the rate-matched AP), bootstrap (the paired bootstrap over trials), reuse
(scores of unchanged runs kept from an earlier report), bf16_check (the Predictor's bf16
path against fp32: AP on labelled trials), suggestion_heuristic and suggestion_figure
(``o2o eval-suggestions``' geometric baseline and its figure).  The results run's records,
tables and page live outside the library, in experiments/.

The paper's metrics (F-score, AP, ROC-AUC, the rate-matched AP) are
:mod:`o2o_core.evaluation.metrics` and the trial scorer is :mod:`o2o_core.evaluation.scoring`;
training-time validation uses both.  Layering (docs/architecture.md): evaluation never
imports training; training imports evaluation.
"""
