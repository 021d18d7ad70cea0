"""Small hand-made (scores, labels) cases, ties included, shared by the metric tests
(tests/core/test_eval_metrics.py: F-score and AP; tests/core/test_rate_metrics.py: AUC and rate-matched AP)."""

FIXED = [
    ([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]),
    ([0.9, 0.9, 0.9, 0.1], [1, 0, 1, 0]),
    ([0.5, 0.5, 0.2, 0.7, 0.51], [1, 0, 1, 0, 1]),
    ([0.3] * 6, [1, 0, 0, 1, 0, 0]),
    ([0.99, 0.01], [0, 1]),
]
