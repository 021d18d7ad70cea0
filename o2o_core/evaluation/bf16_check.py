"""AP change of the bf16 inference path against fp32, on labelled simulated trials.

    python -m o2o_core.evaluation.bf16_check --data data-eval [--tasks placement ...] \\
        [--weights W.safetensors] [--max-trials 300] [--out bf16.json]

For every trial of each held-out split, the Predictor (shipped weights by default) predicts
the whole-scene heatmap of the trial's acting object, once in fp32 and once in bf16, and
reads the score at the trial's query point.  The AP of those scores against the simulated
labels is computed for both (o2o_core.evaluation.metrics), so the change is measured on
real labels rather than on a stand-in (``o2o bench``'s ``bf16_ap_change_points``).  Prints
one JSON line per split and a last one with the largest change.

Scores come from the heatmap (seed logits interpolated to every point), the path the node
serves, not from the critic at the query point that ``o2o eval`` scores; so these APs are
not the RESULTS.md table's.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from o2o_core.data.splits import EVAL_SPLITS, split_path


def heatmap_scores(pred, dataset, indices) -> tuple[np.ndarray, np.ndarray]:
    """(scores [T], labels [T]): heatmap value at each trial's query point."""
    scores, labels = [], []
    for i in indices:
        trial = dataset[int(i)]
        res = pred.predict(trial["scene_xyz"], trial["object_xyz"], scene_normals=trial["scene_normals"])
        scores.append(float(res.heatmap[int(trial["point_index"])]))
        labels.append(int(trial["label"] > 0.5))
    return np.asarray(scores), np.asarray(labels)


def load_predictors(task: str, weights: str | None) -> dict:
    """{'fp32': Predictor, 'bf16': Predictor} of ``weights`` (default: the task's shipped ones)."""
    from o2o_core.inference.predictor import Predictor

    # bf16 even where the CPU emulates it: this measures the bf16 path's accuracy, not its speed
    return {dtype: (Predictor.from_checkpoint(weights, device="cpu", dtype=dtype, emulated_bf16=True) if weights
                    else Predictor.default(task, device="cpu", dtype=dtype, emulated_bf16=True))
            for dtype in ("fp32", "bf16")}


def check_split(task: str, data: Path, split: str, weights: str | None, max_trials: int, seed: int = 0,
                predictors: dict | None = None) -> dict:
    """fp32 and bf16 AP (%) of one split and their difference (points).

    ``predictors`` (from :func:`load_predictors`) saves loading the weights again per split.
    """
    from o2o_core.data import TrialDataset
    from o2o_core.evaluation.metrics import average_precision

    predictors = predictors or load_predictors(task, weights)
    dataset = TrialDataset(split_path(data, task, split))
    rng = np.random.default_rng([seed, len(dataset)])
    indices = np.sort(rng.permutation(len(dataset))[:max_trials])
    result = {"task": task, "split": split, "trials": int(len(indices))}
    per_dtype = {}
    for dtype, pred in predictors.items():
        per_dtype[dtype], labels = heatmap_scores(pred, dataset, indices)
        result[f"ap_{dtype}"] = round(100 * average_precision(per_dtype[dtype], labels), 3)
    result["positives"] = int(labels.sum())
    result["ap_change_points"] = round(result["ap_fp32"] - result["ap_bf16"], 3)
    result["max_abs_score_diff"] = float(np.abs(per_dtype["fp32"] - per_dtype["bf16"]).max())
    return result


def main(argv=None) -> int:
    from o2o_core.tasks import TASK_NAMES

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True, help="dataset root with the held-out splits")
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    parser.add_argument("--weights", help="one checkpoint for every task (default: each task's shipped weights)")
    parser.add_argument("--max-trials", type=int, default=300, help="seeded subset per split")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", help="also write all results as JSON here")
    args = parser.parse_args(argv)
    results = []
    for task in args.tasks:
        predictors = load_predictors(task, args.weights)
        for split in EVAL_SPLITS:
            r = check_split(task, args.data, split, args.weights, args.max_trials, args.seed, predictors)
            results.append(r)
            print(json.dumps(r), flush=True)
    worst = max(results, key=lambda r: abs(r["ap_change_points"]))
    summary = {"max_abs_ap_change_points": abs(worst["ap_change_points"]), "where": f"{worst['task']}/{worst['split']}"}
    print(json.dumps(summary))
    if args.out:
        Path(args.out).write_text(json.dumps({"splits": results, **summary}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
