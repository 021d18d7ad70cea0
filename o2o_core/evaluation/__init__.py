"""Evaluation (``o2o eval``): the paper's metrics, scoring trials, tables and figures.

    from o2o_core.evaluation import average_precision, f_score, binary_metrics, score_trials

Modules: metrics (F-score, AP at threshold 0.5), predict (score simulated trials),
report (JSON reports and the paper-style Markdown tables), figures (heatmaps like the
paper's Fig. 5 and the size/rotation sensitivity figure like Fig. 6), bf16_check (the
Predictor's bf16 path against fp32: AP on labelled trials).
"""

from .metrics import average_precision, binary_metrics, confusion, f_score


def score_trials(*args, **kwargs):
    """:func:`o2o_core.evaluation.predict.score_trials` (imports torch on first use)."""
    from .predict import score_trials as _score
    return _score(*args, **kwargs)


__all__ = ["average_precision", "binary_metrics", "confusion", "f_score", "score_trials"]
