"""Calibrated scores: the network's success probability at the natural positive rate.

The networks train on batches that are half positives (``o2o_core.training.sampler``), so
``sigmoid(logit)`` estimates the success probability under a 50 % prior, not at the rate
at which interactions succeed in the scenes the model is used on.  A :class:`Calibration`
maps a raw logit z to a calibrated logit g(z), g strictly increasing, and the published
score is ``sigmoid(g(z))``:

- ``prior`` (prior shift):  g(z) = z + log(pi / (1 - pi)) - log(q / (1 - q)), with q the
  positive share of the training batches (:data:`TRAINING_RATE`, 0.5) and pi the positive
  rate of the split it was fitted on (Bayes' rule for a change of class prior);
- ``temperature`` (Platt scaling): g(z) = a z + b, a > 0 (a = 1 / temperature), a and b
  minimising the log-loss of the fitting trials;
- ``isotonic``: the pool-adjacent-violators fit of the success rate on z, made strictly
  increasing: one knot per pooled block at (the block's mean logit, the logit of its
  success rate clipped to [1/(2N), 1 - 1/(2N)]), linear between knots, slope 1 beyond the
  outer ones.  The plain step function would give whole blocks one score and so change
  the ranking's ties (hence AP); this form keeps every distinct score distinct.

Each g is strictly increasing, so the order of the scores, their ties, AP and ROC-AUC are
those of the raw scores (in float64; inputs a few ulps apart may round to one value).
:func:`fit_calibration` picks the method by log-loss under cross-validation grouped by
scene (never trials of one scene on both sides).

Stored beside the weights as a sidecar, ``<weights stem>.calibration.json``
(:func:`sidecar_path`; ``run/checkpoint.safetensors`` -> ``run/checkpoint.calibration.json``),
which :meth:`o2o_core.inference.Predictor.from_checkpoint` applies when present.

Calibration quality: :func:`expected_calibration_error` over :func:`reliability_bins`
(equal-width bins by default, 15 of them; ``binning="mass"`` for equal-count bins),
:func:`log_loss`, and :func:`reliability_figure` (matplotlib).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

FORMAT = "o2o-afford-calibration"
FORMAT_VERSION = 1
SIDECAR_SUFFIX = ".calibration.json"
#: Positive share of every training batch (``o2o_core.training.config``: half positives).
TRAINING_RATE = 0.5
METHODS = ("prior", "temperature", "isotonic")
#: Default number of reliability bins.
BINS = 15


class CalibrationError(ValueError):
    """A calibration sidecar cannot be read or does not belong to the weights beside it."""


# ---------------------------------------------------------------------------- primitives
def logit(p) -> np.ndarray:
    """log(p / (1 - p)) in float64 (-inf at 0, +inf at 1)."""
    p = np.asarray(p, dtype=np.float64)
    with np.errstate(divide="ignore"):
        return np.log(p) - np.log1p(-p)


def sigmoid(z) -> np.ndarray:
    """1 / (1 + exp(-z)) in float64, without overflow."""
    z = np.asarray(z, dtype=np.float64)
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def _rate_logit(rate: float) -> float:
    return math.log(rate) - math.log1p(-rate)


def _positive_rate(labels: np.ndarray, what: str = "the fitting trials") -> float:
    if labels.size == 0:
        raise ValueError(f"{what} are empty")
    rate = float(labels.mean())
    if rate == 0.0:
        raise ValueError(f"{what} have no positive trial: nothing to calibrate a success probability on")
    if rate == 1.0:
        raise ValueError(f"{what} have no negative trial: nothing to calibrate a success probability on")
    return rate


def _check_fit_inputs(logits, labels) -> tuple[np.ndarray, np.ndarray]:
    z = np.asarray(logits, dtype=np.float64).reshape(-1)
    y = np.asarray(labels).reshape(-1)
    if z.shape != y.shape:
        raise ValueError(f"logits {z.shape} and labels {y.shape} differ in shape")
    if not np.isfinite(z).all():
        raise ValueError("logits must be finite")
    if not np.isin(y, (0, 1)).all():
        raise ValueError("labels must be 0 or 1")
    return z, y.astype(np.float64)


# ---------------------------------------------------------------------------- the record
@dataclass(frozen=True)
class Calibration:
    """One fitted score calibration (module docstring).

    Attributes:
        method: 'prior', 'temperature' or 'isotonic'.
        params: prior {'shift'}; temperature {'a', 'b'}; isotonic {'x', 'g'} (knots: raw
            logits, calibrated logits, both strictly increasing).
        positive_rate: pi, the positive rate of the fitting trials.
        training_rate: q, the positive share of the training batches.
        task: the model's task ('' when not tied to one).
        weights_sha256: sha256 of the weights file it was fitted for (None: any).
        fitted_on: where it was fitted: split, task, trials, positives, scenes, data, ...
        selection: how the method was chosen (cross-validated log-loss per method, folds).
    """

    method: str
    params: dict
    positive_rate: float
    training_rate: float = TRAINING_RATE
    task: str = ""
    weights_sha256: str | None = None
    fitted_on: dict = field(default_factory=dict)
    selection: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.method not in METHODS:
            raise CalibrationError(f"unknown calibration method {self.method!r}; expected one of {', '.join(METHODS)}")
        p = self.params
        try:
            if self.method == "prior":
                values = [float(p["shift"])]
            elif self.method == "temperature":
                values = [float(p["a"]), float(p["b"])]
                if not values[0] > 0:
                    raise CalibrationError(f"temperature calibration needs a > 0, got a = {values[0]}")
            else:
                x, g = np.asarray(p["x"], np.float64), np.asarray(p["g"], np.float64)
                if x.ndim != 1 or x.shape != g.shape or len(x) < 1:
                    raise CalibrationError("isotonic calibration needs knots x and g of one equal length >= 1")
                if np.any(np.diff(x) <= 0) or np.any(np.diff(g) <= 0):
                    raise CalibrationError("isotonic calibration knots must be strictly increasing")
                values = [*x, *g]
        except (KeyError, TypeError) as exc:
            raise CalibrationError(f"{self.method} calibration parameters {p!r} are incomplete: {exc}") from None
        if not np.isfinite(values).all():
            raise CalibrationError(f"{self.method} calibration parameters must be finite")
        if not 0.0 < float(self.positive_rate) < 1.0:
            raise CalibrationError(f"positive_rate must be in (0, 1), got {self.positive_rate}")

    # ------------------------------------------------------------------ applying
    def calibrated_logits(self, z) -> np.ndarray:
        """g(z) of raw logits ``z`` (any shape, float64 out; +-inf stay +-inf)."""
        z = np.asarray(z, dtype=np.float64)
        if self.method == "prior":
            return z + float(self.params["shift"])
        if self.method == "temperature":
            return float(self.params["a"]) * z + float(self.params["b"])
        x = np.asarray(self.params["x"], np.float64)
        g = np.asarray(self.params["g"], np.float64)
        out = np.interp(z, x, g)
        with np.errstate(invalid="ignore"):
            out = np.where(z < x[0], g[0] + (z - x[0]), out)
            return np.where(z > x[-1], g[-1] + (z - x[-1]), out)

    def apply(self, values, logits: bool = False):
        """Calibrated success probabilities of raw probabilities ``values`` (or raw logits,
        ``logits=True``): a numpy array (float64) for array-likes, a tensor of the input's
        dtype and device for a torch tensor.  Same shape as ``values``."""
        try:
            import torch
        except ImportError:            # pragma: no cover - torch is a dependency
            torch = None
        if torch is not None and isinstance(values, torch.Tensor):
            out = self.apply(values.detach().cpu().double().numpy(), logits=logits)
            return torch.from_numpy(out).to(device=values.device, dtype=values.dtype)
        z = np.asarray(values, np.float64) if logits else logit(values)
        return sigmoid(self.calibrated_logits(z))

    # ------------------------------------------------------------------ storage
    def to_json(self) -> dict:
        """The sidecar's content (JSON-able; floats kept exactly)."""
        body = asdict(self)
        return {"format": FORMAT, "format_version": FORMAT_VERSION, **body}

    @classmethod
    def from_json(cls, data: dict, where: str = "calibration") -> Calibration:
        """Inverse of :meth:`to_json`; CalibrationError on anything else."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CalibrationError(f"{where} is not an {FORMAT} file")
        if data.get("format_version") != FORMAT_VERSION:
            raise CalibrationError(f"{where} has format_version {data.get('format_version')!r}, "
                                   f"this code reads {FORMAT_VERSION}")
        names = ("method", "params", "positive_rate", "training_rate", "task", "weights_sha256",
                 "fitted_on", "selection")
        missing = [n for n in ("method", "params", "positive_rate") if n not in data]
        if missing:
            raise CalibrationError(f"{where} lacks {', '.join(missing)}")
        return cls(**{n: data[n] for n in names if n in data})

    def describe(self) -> str:
        """One line: the method and its parameters."""
        if self.method == "prior":
            return f"prior shift {self.params['shift']:+.4f} (pi {self.positive_rate:.4f}, q {self.training_rate})"
        if self.method == "temperature":
            return f"temperature a {self.params['a']:.4f}, b {self.params['b']:+.4f}"
        return f"isotonic, {len(self.params['x'])} knots"


# ---------------------------------------------------------------------------- sidecar files
def sidecar_path(weights) -> Path:
    """``<stem>.calibration.json`` of a weights file (``x.safetensors`` or its ``x.json``) or
    of a run directory (its ``checkpoint.safetensors``)."""
    path = Path(weights)
    if path.is_dir():
        path = path / "checkpoint.safetensors"
    if path.suffix in (".safetensors", ".json") and not path.name.endswith(SIDECAR_SUFFIX):
        path = path.with_suffix("")
    return path.with_name(path.name + SIDECAR_SUFFIX)


def save_calibration(calibration: Calibration, path) -> Path:
    """Write ``calibration`` to ``path`` (a sidecar path; written whole or not at all)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(json.dumps(calibration.to_json(), indent=2, sort_keys=True) + "\n")
    partial.replace(path)
    return path


def load_calibration(path) -> Calibration:
    """Read a sidecar (CalibrationError when it is unreadable or malformed)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CalibrationError(f"calibration {path} cannot be read: {exc}") from None
    return Calibration.from_json(data, str(path))


def find_calibration(weights, weights_sha256: str | None = None, task: str | None = None) -> Calibration | None:
    """The sidecar beside ``weights``, or None when there is none.

    CalibrationError when it was fitted for other weights (``weights_sha256``, the
    checkpoint's) or another task: a stale sidecar is never applied silently.
    """
    path = sidecar_path(weights)
    if not path.is_file():
        return None
    cal = load_calibration(path)
    if weights_sha256 and cal.weights_sha256 and cal.weights_sha256 != weights_sha256:
        raise CalibrationError(f"{path} was fitted for weights {cal.weights_sha256[:16]}, not for "
                               f"{weights_sha256[:16]} beside it: fit it again with `o2o calibrate` or remove it")
    if task and cal.task and cal.task != task:
        raise CalibrationError(f"{path} calibrates a {cal.task} model, not {task}")
    return cal


# ---------------------------------------------------------------------------- fitting
def fit_prior(logits, labels, training_rate: float = TRAINING_RATE, **record) -> Calibration:
    """Prior shift to the positive rate pi of ``labels`` [T] (``logits`` [T] are only checked)."""
    _, y = _check_fit_inputs(logits, labels)
    pi = _positive_rate(y)
    shift = _rate_logit(pi) - _rate_logit(float(training_rate))
    return Calibration("prior", {"shift": shift}, pi, float(training_rate), **record)


def _platt(z: np.ndarray, y: np.ndarray, start: tuple[float, float], iterations: int = 100) -> tuple[float, float]:
    """(a, b) minimising the mean log-loss of sigmoid(a z + b): Newton steps with backtracking."""

    def loss(a, b):
        t = a * z + b
        return float(np.mean(np.logaddexp(0.0, t) - y * t))

    a, b = start
    current = loss(a, b)
    for _ in range(iterations):
        p = sigmoid(a * z + b)
        r = p - y
        grad = np.array([np.mean(r * z), np.mean(r)])
        w = p * (1.0 - p)
        hess = np.array([[np.mean(w * z * z), np.mean(w * z)], [np.mean(w * z), np.mean(w)]]) + 1e-12 * np.eye(2)
        step = np.linalg.solve(hess, grad)
        scale = 1.0
        while scale > 1e-10:
            na, nb = a - scale * step[0], b - scale * step[1]
            new = loss(na, nb)
            if new <= current:
                break
            scale *= 0.5
        else:
            break
        a, b, improvement, current = na, nb, current - new, new
        if improvement < 1e-13:
            break
    return float(a), float(b)


def fit_temperature(logits, labels, training_rate: float = TRAINING_RATE, **record) -> Calibration:
    """Platt scaling g(z) = a z + b by log-loss on ``logits`` [T] and ``labels`` [T];
    ValueError when the best a is not positive (the scores rank failures above successes)."""
    z, y = _check_fit_inputs(logits, labels)
    pi = _positive_rate(y)
    a, b = _platt(z, y, (1.0, _rate_logit(pi) - _rate_logit(float(training_rate))))
    if not a > 0:
        raise ValueError(f"the best temperature fit has slope a = {a:.4g} <= 0: these scores do not rank "
                         "successes above failures, so no increasing calibration fits them")
    return Calibration("temperature", {"a": a, "b": b}, pi, float(training_rate), **record)


def _pool_adjacent_violators(z: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Blocks of the isotonic regression of y on z: (mean z, success rate, count) per block,
    in increasing z; equal z always share a block, and block rates strictly increase."""
    values, inverse = np.unique(z, return_inverse=True)
    counts = np.bincount(inverse).astype(np.float64)
    sums_y = np.bincount(inverse, weights=y)
    sums_z = values * counts
    stack: list[list[float]] = []          # [sum z, sum y, count]
    for sz, sy, n in zip(sums_z, sums_y, counts):
        stack.append([sz, sy, n])
        while len(stack) > 1 and stack[-2][1] / stack[-2][2] >= stack[-1][1] / stack[-1][2]:
            top = stack.pop()
            stack[-1] = [stack[-1][0] + top[0], stack[-1][1] + top[1], stack[-1][2] + top[2]]
    blocks = np.asarray(stack)
    return blocks[:, 0] / blocks[:, 2], blocks[:, 1] / blocks[:, 2], blocks[:, 2]


def fit_isotonic(logits, labels, training_rate: float = TRAINING_RATE, **record) -> Calibration:
    """Strictly increasing isotonic calibration (module docstring) of ``logits`` [T], ``labels`` [T]."""
    z, y = _check_fit_inputs(logits, labels)
    pi = _positive_rate(y)
    x, rate, _ = _pool_adjacent_violators(z, y)
    eps = 0.5 / len(z)
    g = logit(np.clip(rate, eps, 1.0 - eps))
    return Calibration("isotonic", {"x": x.tolist(), "g": g.tolist()}, pi, float(training_rate), **record)


FITTERS = {"prior": fit_prior, "temperature": fit_temperature, "isotonic": fit_isotonic}


def scene_folds(groups, folds: int, seed: int = 0) -> np.ndarray:
    """Fold [T] of each trial, whole scenes per fold: ``groups`` [T] (a scene id per trial)
    -> ints in [0, folds), the scenes dealt round-robin in a seeded random order."""
    _, inverse = np.unique(np.asarray(groups), return_inverse=True)
    scenes = int(inverse.max()) + 1 if inverse.size else 0
    if scenes < 2:
        raise ValueError("cross-validation needs trials of at least two scenes")
    order = np.random.default_rng([seed, 29]).permutation(scenes)
    fold_of_scene = np.empty(scenes, np.int64)
    fold_of_scene[order] = np.arange(scenes) % min(folds, scenes)
    return fold_of_scene[inverse.reshape(-1)]


def cross_validated_log_loss(logits, labels, groups, methods=METHODS, folds: int = 5, seed: int = 0,
                             training_rate: float = TRAINING_RATE) -> dict[str, float]:
    """Mean log-loss of each method's out-of-fold calibrated scores (folds of whole scenes,
    :func:`scene_folds`); also 'none', the raw scores.  A method that cannot be fitted on
    some fold (e.g. a fold without positives) scores inf."""
    z, y = _check_fit_inputs(logits, labels)
    fold = scene_folds(groups, folds, seed)
    out = {"none": log_loss(sigmoid(z), y)}
    for method in methods:
        probs = np.empty_like(z)
        try:
            for k in np.unique(fold):
                train, test = fold != k, fold == k
                cal = FITTERS[method](z[train], y[train], training_rate)
                probs[test] = cal.apply(z[test], logits=True)
        except ValueError:
            out[method] = math.inf
            continue
        out[method] = log_loss(probs, y)
    return out


def fit_calibration(logits, labels, groups, method: str = "auto", folds: int = 5, seed: int = 0,
                    training_rate: float = TRAINING_RATE, **record) -> Calibration:
    """Fit on all of ``logits`` [T] / ``labels`` [T]; ``method`` 'auto' takes the method of
    least cross-validated log-loss (:func:`cross_validated_log_loss`, folds of whole scenes
    ``groups`` [T]).  ``record``: the Calibration's task, weights_sha256, fitted_on."""
    if method != "auto" and method not in METHODS:
        raise ValueError(f"unknown calibration method {method!r}; expected auto or one of {', '.join(METHODS)}")
    z, y = _check_fit_inputs(logits, labels)
    _positive_rate(y)
    scores = cross_validated_log_loss(z, y, groups, METHODS if method == "auto" else (method,), folds, seed,
                                      training_rate)
    chosen = method if method != "auto" else min(METHODS, key=lambda m: (scores[m], METHODS.index(m)))
    selection = {"requested": method, "folds": int(min(folds, len(np.unique(np.asarray(groups))))),
                 "cv_log_loss": {m: (v if math.isfinite(v) else None) for m, v in scores.items()},
                 "seed": int(seed)}
    return FITTERS[chosen](z, y, training_rate, selection=selection, **record)


# ---------------------------------------------------------------------------- measuring
def log_loss(probabilities, labels, eps: float = 1e-15) -> float:
    """Mean negative log-likelihood of 0/1 ``labels`` [T] under ``probabilities`` [T]
    (clipped to [eps, 1 - eps]); NaN for no trial."""
    p = np.clip(np.asarray(probabilities, np.float64).reshape(-1), eps, 1.0 - eps)
    y = np.asarray(labels, np.float64).reshape(-1)
    if p.shape != y.shape:
        raise ValueError(f"probabilities {p.shape} and labels {y.shape} differ in shape")
    if not len(p):
        return math.nan
    return float(-np.mean(y * np.log(p) + (1.0 - y) * np.log1p(-p)))


def reliability_bins(probabilities, labels, bins: int = BINS, binning: str = "width") -> dict[str, np.ndarray]:
    """Per bin: count, mean predicted probability, observed success rate (NaN where empty),
    and the bin's score range [lower, upper].

    ``binning`` 'width': ``bins`` equal-width bins of [0, 1] (a score of exactly 1 in the
    last); 'mass': the trials sorted by score, cut into ``bins`` runs of (nearly) equal count.
    """
    p = np.asarray(probabilities, np.float64).reshape(-1)
    y = np.asarray(labels, np.float64).reshape(-1)
    if p.shape != y.shape:
        raise ValueError(f"probabilities {p.shape} and labels {y.shape} differ in shape")
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    if binning == "width":
        which = np.minimum((p * bins).astype(np.int64), bins - 1)
        lower, upper = np.arange(bins) / bins, np.arange(1, bins + 1) / bins
    elif binning == "mass":
        runs = np.array_split(np.argsort(p, kind="mergesort"), bins)
        which = np.empty(len(p), np.int64)
        for b, rows in enumerate(runs):
            which[rows] = b
        lower = np.array([p[rows].min() if len(rows) else np.nan for rows in runs])
        upper = np.array([p[rows].max() if len(rows) else np.nan for rows in runs])
    else:
        raise ValueError(f"binning must be 'width' or 'mass', got {binning!r}")
    count = np.bincount(which, minlength=bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(which, weights=p, minlength=bins) / count
        rate = np.bincount(which, weights=y, minlength=bins) / count
    return {"count": count.astype(np.int64), "mean_score": mean, "rate": rate, "lower": lower, "upper": upper}


def expected_calibration_error(probabilities, labels, bins: int = BINS, binning: str = "width") -> float:
    """ECE = sum_b (n_b / N) |mean score_b - success rate_b| over :func:`reliability_bins`;
    NaN for no trial."""
    table = reliability_bins(probabilities, labels, bins, binning)
    count = table["count"]
    total = count.sum()
    if total == 0:
        return math.nan
    full = count > 0
    return float(np.sum(count[full] / total * np.abs(table["mean_score"][full] - table["rate"][full])))


def calibration_summary(probabilities, labels, bins: int = BINS) -> dict:
    """ECE (equal-width and equal-mass bins), log-loss, mean score and success rate, counts."""
    y = np.asarray(labels).reshape(-1)
    p = np.asarray(probabilities, np.float64).reshape(-1)
    return {"ece": expected_calibration_error(p, y, bins, "width"),
            "ece_equal_mass": expected_calibration_error(p, y, bins, "mass"),
            "log_loss": log_loss(p, y), "mean_score": float(p.mean()) if len(p) else math.nan,
            "positive_rate": float(y.mean()) if len(y) else math.nan,
            "trials": int(len(y)), "positives": int(y.sum()), "bins": int(bins)}


def ece_change_interval(before, after, labels, groups, bins: int = BINS, draws: int = 1000,
                        seed: int = 0) -> dict:
    """95 % scene-bootstrap intervals of the ECE of ``before`` [T] and ``after`` [T] (two
    scorings of the same trials) and of their difference after - before: each draw resamples
    whole scenes (``groups`` [T]) with replacement and measures both on the same trials."""
    before, after = np.asarray(before, np.float64), np.asarray(after, np.float64)
    labels = np.asarray(labels)
    _, scene = np.unique(np.asarray(groups), return_inverse=True)
    scene = scene.reshape(-1)
    members = [np.flatnonzero(scene == s) for s in range(int(scene.max()) + 1)] if scene.size else []
    rng = np.random.default_rng([seed, 37])
    values = []
    for _ in range(int(draws)):
        rows = np.concatenate([members[s] for s in rng.integers(0, len(members), len(members))])
        b = expected_calibration_error(before[rows], labels[rows], bins)
        a = expected_calibration_error(after[rows], labels[rows], bins)
        values.append((b, a, a - b))
    lo, hi = np.percentile(np.asarray(values), [2.5, 97.5], axis=0) if values else (np.full(3, np.nan),) * 2
    return {"before": [float(lo[0]), float(hi[0])], "after": [float(lo[1]), float(hi[1])],
            "change": [float(lo[2]), float(hi[2])], "draws": int(draws), "scenes": len(members)}


def reliability_figure(path, curves: dict, bins: int = BINS, title: str = "") -> Path:
    """PNG reliability diagram: per curve (``curves``: label -> (probabilities [T], labels [T]))
    the observed success rate against the mean score of each equal-width bin, the diagonal
    (perfect calibration), and below, the trials per bin (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(5.2, 6.2), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 1]})
    top.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="perfectly calibrated")
    width = 1.0 / bins / (len(curves) + 1)
    for i, (label, (probs, labels)) in enumerate(curves.items()):
        table = reliability_bins(probs, labels, bins, "width")
        full = table["count"] > 0
        ece = expected_calibration_error(probs, labels, bins, "width")
        top.plot(table["mean_score"][full], table["rate"][full], marker="o", ms=4, lw=1.2,
                 label=f"{label} (ECE {ece:.3f})")
        bottom.bar(table["lower"] + (i + 0.5) * width, table["count"], width=width, label=label, log=True)
    top.set_ylabel("observed success rate")
    top.set_xlim(0, 1)
    top.set_ylim(0, 1)
    top.legend(fontsize=7, loc="upper left")
    if title:
        top.set_title(title, fontsize=9)
    bottom.set_xlabel(f"predicted success probability ({bins} equal-width bins)")
    bottom.set_ylabel("trials")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
