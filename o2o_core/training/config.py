"""Training hyper-parameters (paper appendix "More Details on Training" and the reference code).

Defaults are the reference trainer's values: binary cross-entropy, batch 32, Adam with
learning rate 1e-3 decayed by 0.9 every 5000 steps, weight decay 1e-5, equal numbers of
positives and negatives in every batch, category-balanced sampling, and for placement and
fitting augmented negatives drawn from applicable-but-not-possible scan points.

Augmentation (label-preserving transformations of one trial, applied on the fly):

* **yaw** of the *whole* input (scene and acting object together) about the up axis z by
  an angle uniform in ``[-yaw_range_deg, +yaw_range_deg]``.  Gravity is along z, so a
  rigid rotation of the whole world about z changes no outcome for placement, fitting and
  stacking (their start offsets r_T(O) only depend on the object's height, which yaw does
  not change).  Pushing pushes along +x of cambase, so rotating the scene but not the push
  direction would change the label: its default range is 0.
* **mirror** y -> -y of the whole input with probability 1/2 (the mirrored world is a
  valid world; the push direction +x is unchanged), for every task.
* **scale jitter**: the whole input (scene and object) scaled by a factor uniform in
  ``[1 - scale_jitter, 1 + scale_jitter]``.  Physics is only approximately scale
  invariant, so the jitter is small (5 %).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field

from o2o_core.config_flags import option
from o2o_core.methods import METHODS
from o2o_core.tasks import TASK_NAMES, get_task

#: Tasks whose trainer adds augmented negatives (reference: all but pushing/stacking).
AUGMENTED_NEGATIVE_TASKS: frozenset[str] = frozenset({"placement", "fitting"})
#: Default yaw augmentation range per task, degrees.
DEFAULT_YAW_RANGE_DEG: dict[str, float] = {
    "placement": 180.0, "fitting": 180.0, "pushing": 0.0, "stacking": 180.0,
}
#: The trainable methods (one list for every package: o2o_core/methods.py, torch-free).
METHOD_NAMES: tuple[str, ...] = METHODS
PRESET_NAMES: tuple[str, ...] = ("small", "paper")


def _yaw_default_text() -> str:
    """'180, pushing 0': the usual yaw range of :data:`DEFAULT_YAW_RANGE_DEG`, then the exceptions."""
    usual = Counter(DEFAULT_YAW_RANGE_DEG.values()).most_common(1)[0][0]
    others = [f"{task} {deg:g}" for task, deg in DEFAULT_YAW_RANGE_DEG.items() if deg != usual]
    return ", ".join([f"{usual:g}"] + others)


@dataclass
class AugmentConfig:
    """Label-preserving augmentation of one trial (see the module docstring)."""

    yaw_range_deg: float = option(0.0, flag="--yaw-range", flag_default=None,
                                  help=f"yaw augmentation, degrees (default: {_yaw_default_text()})")
    mirror_y: bool = option(True, flag="--no-mirror", switch=False, help="no y-mirror augmentation")
    scale_jitter: float = option(0.05, help="scale augmentation (default %(default)s)")

    def validate(self) -> None:
        if not 0.0 <= self.yaw_range_deg <= 180.0:
            raise ValueError(f"yaw_range_deg must be in [0, 180], got {self.yaw_range_deg}")
        if not 0.0 <= self.scale_jitter < 0.5:
            raise ValueError(f"scale_jitter must be in [0, 0.5), got {self.scale_jitter}")

    @classmethod
    def for_task(cls, task: str) -> AugmentConfig:
        """The documented default augmentation of ``task``."""
        return cls(yaw_range_deg=DEFAULT_YAW_RANGE_DEG[get_task(task).name])


@dataclass
class TrainConfig:
    """Everything that decides one training run; stored in the run's checkpoint JSON.

    Attributes:
        task, method, preset: what is trained (names of ``o2o_core.models``).
        steps: total optimisation steps (a resumed run continues up to this number).
        batch_size: global batch (split evenly over DDP processes); even, half positives.
        lr, lr_decay, lr_decay_every, weight_decay: Adam + StepLR, per step.
        augmented_negatives: draw extra negatives at applicable-but-not-possible points.
        category_balanced: sample scene categories uniformly inside each label class.
        augment: :class:`AugmentConfig`.
        seed: decides initial weights, every batch and every augmentation.
        checkpoint_every, val_every, log_every: in steps (0 disables periodic ones).
        val_size: None (default) scores the whole validation split at every validation;
            N > 0 a fixed, seeded subset of N trials (quick runs only: a subset's AP is
            noisier, and the recorded runs never use one); 0 no validation.
        num_workers: DataLoader worker processes (0 = load in the training process).
        threads: torch intra-op threads (None = leave torch's default).
        device: ``auto`` | ``cpu`` | ``cuda`` | ``cuda:N``.
        amp: ``none`` (float32) | ``bf16`` (autocast to bfloat16: AMX/tensor cores; the
            loss, BatchNorm and the optimiser stay float32).
        scene_points, object_points: points fed to the network per scene / object; None
            takes the preset's numbers (or the data's when the preset has none).
        queries: trials per scanned scene in a batch.  1 (default) is the one-query path:
            every sample its own scene subsample and encoding.  Q > 1 draws grouped
            batches of ``batch_size / Q`` scans (even) x Q trials, each scan and each
            distinct acting object encoded once (training/grouped_sampler.py).
        init, init_sha256: the weights file the run started from (``--init``) and its
            sha256, or None for freshly initialised weights (training/init_weights.py).
    """

    # ``option``: also a flag of ``o2o train`` (o2o_core/config_flags.py), its default and help here
    task: str = option("placement", required=True, choices=TASK_NAMES)
    method: str = option("ours", choices=METHOD_NAMES)
    preset: str = option("small", choices=PRESET_NAMES)
    steps: int = option(1000, help="total optimisation steps (default %(default)s)")
    batch_size: int = option(32, help="global batch, half positives (default %(default)s)")
    lr: float = option(1e-3)
    lr_decay: float = option(0.9, help="StepLR factor (default %(default)s)")
    lr_decay_every: int = option(5000, help="steps between decays (default %(default)s)")
    weight_decay: float = option(1e-5)
    augmented_negatives: bool | None = option(
        None, flag="--no-augmented-negatives", switch=False,
        help="placement/fitting: do not add applicable-but-not-possible negatives")
    category_balanced: bool = option(True, flag="--no-category-balance", switch=False,
                                     help="sample trials uniformly")
    augment: AugmentConfig | None = None
    seed: int = option(0)
    checkpoint_every: int = option(500, help="steps (0: only at the end)")
    val_every: int = option(250, help="steps (0: only at the end)")
    log_every: int = option(10, help="steps between log.csv rows")
    val_size: int | None = option(None, help="validation trials: default the whole validation split; N a fixed, "
                                             "seeded subset of N (quick runs); 0 no validation")
    num_workers: int = option(0, flag="--workers", help="DataLoader worker processes (default %(default)s)")
    threads: int | None = option(None, help="torch CPU threads")
    device: str = option("auto", help="auto | cpu | cuda[:N] (default %(default)s)")
    amp: str = option("none", choices=("none", "bf16"),
                      help="bf16 autocast for the network (default %(default)s: float32); on a CPU without "
                           "native bf16 (AMX / AVX512-BF16) the run stays float32 and warns")
    scene_points: int | None = option(
        None, help="scene points fed per sample (default: the preset's n; smaller only for smoke tests)")
    object_points: int | None = option(None, help="object points fed per sample (default: the preset's m)")
    queries: int = option(1, metavar="Q",
                          help="trials per scanned scene in a batch: batch-size/Q scans (even) x Q trials, each "
                               "scan and acting object encoded once (default %(default)s: one query per sample)")
    init: str | None = option(None, metavar="WEIGHTS",
                              help="start from these weights (a .safetensors of the same method, preset and "
                                   "task, e.g. o2o_core/weights/<task>.safetensors) with a fresh optimiser; "
                                   "recorded in the run")
    init_sha256: str | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.task = get_task(self.task).name
        if self.augmented_negatives is None:
            self.augmented_negatives = self.task in AUGMENTED_NEGATIVE_TASKS
        if self.augment is None:
            self.augment = AugmentConfig.for_task(self.task)
        elif isinstance(self.augment, dict):
            self.augment = AugmentConfig(**self.augment)
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field."""
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")
        if self.batch_size < 2 or self.batch_size % 2:
            raise ValueError(f"batch_size must be even and >= 2 (half positives), got {self.batch_size}")
        if self.lr <= 0 or not 0 < self.lr_decay <= 1 or self.lr_decay_every < 1:
            raise ValueError("lr must be > 0, lr_decay in (0, 1], lr_decay_every >= 1")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        for name in ("checkpoint_every", "val_every", "log_every", "val_size", "num_workers"):
            if getattr(self, name) is not None and getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("scene_points", "object_points", "threads"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        if self.queries < 1:
            raise ValueError(f"queries must be >= 1, got {self.queries}")
        if self.queries > 1 and (self.batch_size % self.queries or (self.batch_size // self.queries) % 2):
            raise ValueError(f"batch_size {self.batch_size} must be an even number of groups of "
                             f"queries={self.queries} (batch_size / queries even)")
        if self.amp not in ("none", "bf16"):
            raise ValueError(f"amp must be 'none' or 'bf16', got {self.amp!r}")
        self.augment.validate()

    def to_dict(self) -> dict:
        """JSON-able dict (round-trips through :meth:`from_dict`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown training config keys: {', '.join(sorted(unknown))}")
        return cls(**data)
