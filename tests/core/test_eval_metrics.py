"""F-score / AP (o2o_core.evaluation.metrics) against independent reference computations,
and the paper-style tables (o2o_core.evaluation.report)."""

import math

import numpy as np
import pytest
from helpers.metric_cases import FIXED

from o2o_core.evaluation.metrics import average_precision, binary_metrics, confusion, f_score
from o2o_core.evaluation.report import data_table, markdown_table, ours_beats_baselines


def reference_ap(scores, labels):
    """AP by its per-positive definition: the mean, over positive trials i, of the precision
    among all trials scored >= s_i (ties share one threshold).  O(T^2), no sorting."""
    scores, labels = list(map(float, scores)), list(map(int, labels))
    precisions = []
    for s_i, y_i in zip(scores, labels):
        if y_i != 1:
            continue
        above = [y for s, y in zip(scores, labels) if s >= s_i]
        precisions.append(sum(above) / len(above))
    return sum(precisions) / len(precisions)


def reference_f1(scores, labels, threshold=0.5):
    tp = fp = fn = 0
    for s, y in zip(scores, labels):
        predicted = s > threshold
        tp += predicted and y == 1
        fp += predicted and y == 0
        fn += (not predicted) and y == 1
    return 0.0 if tp == 0 else 2 * tp / (2 * tp + fp + fn)


@pytest.mark.parametrize("scores,labels", FIXED)
def test_ap_matches_reference_on_fixed_arrays(scores, labels):
    assert average_precision(scores, labels) == pytest.approx(reference_ap(scores, labels), abs=1e-12)


def test_ap_known_value_and_extremes():
    # the textbook example (also scikit-learn's documentation): 0.8333...
    assert average_precision([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == pytest.approx(5 / 6)
    assert average_precision([0.9, 0.8, 0.1], [1, 1, 0]) == pytest.approx(1.0)
    assert average_precision([0.1, 0.2, 0.9], [1, 1, 0]) == pytest.approx((1 / 2 + 2 / 3) / 2)
    assert math.isnan(average_precision([0.2, 0.3], [0, 0]))


def test_ap_and_f1_match_reference_on_random_arrays():
    rng = np.random.default_rng(3)
    for _ in range(30):
        t = int(rng.integers(5, 80))
        labels = (rng.random(t) < rng.uniform(0.1, 0.9)).astype(int)
        labels[0] = 1
        scores = np.round(rng.random(t), int(rng.integers(1, 4)))   # coarse rounding makes ties
        assert average_precision(scores, labels) == pytest.approx(reference_ap(scores, labels), abs=1e-12)
        assert f_score(scores, labels) == pytest.approx(reference_f1(scores, labels), abs=1e-12)


def test_threshold_is_strict_and_confusion_counts():
    scores, labels = [0.5, 0.6, 0.4, 0.7, 0.2], [1, 1, 0, 0, 0]
    assert confusion(scores, labels) == {"tp": 1, "fp": 1, "tn": 2, "fn": 1}   # 0.5 is "failure"
    m = binary_metrics(scores, labels)
    assert m["f_score"] == pytest.approx(reference_f1(scores, labels)) == pytest.approx(0.5)
    assert m["precision"] == pytest.approx(0.5) and m["recall"] == pytest.approx(0.5)
    assert m["accuracy"] == pytest.approx(3 / 5) and m["count"] == 5 and m["positives"] == 2


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="shape"):
        average_precision([0.1, 0.2], [1])
    with pytest.raises(ValueError, match="0 or 1"):
        f_score([0.1, 0.2], [1, 2])
    with pytest.raises(ValueError, match="finite"):
        binary_metrics([0.1, float("nan")], [1, 0])


def _report(task, values):
    runs = []
    for method, (f_a, f_b, ap_a, ap_b) in values.items():
        runs.append({"method": method, "metrics": {
            "train_cat_test_shape": {"f_score": f_a, "ap": ap_a},
            "test_cat": {"f_score": f_b, "ap": ap_b}}})
    return {"task": task, "runs": runs,
            "splits": {"train_cat_test_shape": {"trials": 10, "positives": 4},
                       "test_cat": {"trials": 20, "positives": 5}}}


def test_markdown_table_has_the_papers_format():
    report = _report("fitting", {"ours": (0.736, 0.803, 0.801, 0.863), "b-bbox": (0.695, 0.795, 0.801, 0.806),
                                 "b-posnor": (0.454, 0.593, 0.468, 0.667), "ablated": (0.68, 0.783, 0.778, 0.842)})
    table = markdown_table([report])
    lines = table.strip().splitlines()
    assert lines[0] == "| task | method | F-score (%) | AP (%) |"
    assert lines[2] == "| fitting | B-PosNor | 45.4 / 59.3 | 46.8 / 66.7 |"
    assert lines[3] == "|  | B-Bbox | 69.5 / 79.5 | **80.1** / 80.6 |"   # a tie is bold twice
    assert lines[-1] == "|  | Ours | **73.6** / **80.3** | **80.1** / **86.3** |"
    assert "Ablated" not in table                    # the comparison table has no ablation row
    ablation = markdown_table([report], ("ablated", "ours")).strip().splitlines()
    assert ablation[2] == "| fitting | Ablated | 68.0 / 78.3 | 77.8 / 84.2 |"
    assert "| fitting | 10 | 4 |" not in data_table([report])
    assert "| fitting | test_cat | 20 | 5 | 25.0 % |" in data_table([report])


def test_ours_beats_baselines_is_strict_per_split():
    report = _report("pushing", {"ours": (0.3, 0.3, 0.47, 0.40), "b-bbox": (0.3, 0.3, 0.39, 0.40)})
    assert ours_beats_baselines(report) == {"train_cat_test_shape": True, "test_cat": False}
