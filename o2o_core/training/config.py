"""Training hyper-parameters (paper appendix "More Details on Training" and the reference code).

Defaults: binary cross-entropy, batch 32, Adam with learning rate 1e-3 and weight decay
1e-5, equal numbers of positives and negatives in every batch, and for placement and
fitting augmented negatives drawn from applicable-but-not-possible scan points (the
reference trainer's values); each label class drawn in its natural proportions, the
learning rate annealed by a cosine to 1e-5 over the run's steps, and the weights that are
validated and saved an exponential moving average (the recipe of docs/training.md).  The
recipe before (category-balanced pools, StepLR x0.9 every 5000 steps, the last weights)
stays selectable: ``--sampler category-balanced --lr-schedule step --ema-decay 0``, and a
stored config that predates a recipe field reads as that recipe (:data:`LEGACY_RECIPE`).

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
from o2o_core.presets import PRESETS
from o2o_core.tasks import TASK_NAMES, get_task
from o2o_core.training.sampler import POOL_WEIGHTS

#: Tasks whose trainer adds augmented negatives (reference: all but pushing/stacking).
AUGMENTED_NEGATIVE_TASKS: frozenset[str] = frozenset({"placement", "fitting"})
#: Default yaw augmentation range per task, degrees.
DEFAULT_YAW_RANGE_DEG: dict[str, float] = {
    "placement": 180.0, "fitting": 180.0, "pushing": 0.0, "stacking": 180.0,
}
#: The trainable methods (one list for every package: o2o_core/methods.py, torch-free).
METHOD_NAMES: tuple[str, ...] = METHODS
#: The network presets (o2o_core/presets.py, torch-free), in their table's order.
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)
#: Learning-rate schedules (o2o_core/training/schedule.py); the first is the default.
LR_SCHEDULES: tuple[str, ...] = ("cosine", "step")
#: The recipe of a stored config without these fields: it was trained before they existed.
LEGACY_RECIPE: dict = {"sampler": "category-balanced", "lr_schedule": "step", "ema_decay": 0.0,
                       "bn_recompute": 0}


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
        lr, weight_decay: Adam's.
        lr_schedule: ``cosine`` (default) | ``step`` (training/schedule.py).
        lr_min, lr_warmup, lr_horizon: the cosine's floor, its linear warm-up steps and
            the step it reaches the floor at (None: ``steps``; a run trained in several
            ``--resume`` legs names its final step count here).
        lr_decay, lr_decay_every: ``step``'s StepLR factor and interval, per step.
        ema_decay: decay of the weights' exponential moving average (training/ema.py), the
            weights that are validated and saved; 0 validates and saves the last weights.
        bn_recompute: N > 0 recomputes the BatchNorm statistics of the saved weights over
            N training batches before each validation and save (training/batchnorm.py).
        augmented_negatives: draw extra negatives at applicable-but-not-possible points.
        sampler: how each label class is drawn: ``natural`` (uniformly over its trials) or
            ``category-balanced`` (scene categories uniformly) (training/sampler.py).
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
    lr_schedule: str = option("cosine", choices=LR_SCHEDULES,
                              help="cosine: warm-up, then a half cosine from --lr to --lr-min at --lr-horizon; "
                                   "step: StepLR, --lr x --lr-decay every --lr-decay-every steps, whatever the "
                                   "budget (the recipe before) (default %(default)s)")
    lr_min: float = option(1e-5, help="cosine: the rate at the horizon and after (default %(default)s)")
    lr_warmup: int = option(0, metavar="STEPS",
                            help="cosine: linear warm-up from lr/STEPS to --lr over the first STEPS steps "
                                 "(default %(default)s)")
    lr_horizon: int | None = option(None, metavar="STEPS",
                                    help="cosine: the step the rate reaches --lr-min (default: --steps); a run "
                                         "trained in several --resume legs gives its final step count here")
    lr_decay: float = option(0.9, help="step: StepLR factor (default %(default)s)")
    lr_decay_every: int = option(5000, help="step: steps between decays (default %(default)s)")
    weight_decay: float = option(1e-5)
    augmented_negatives: bool | None = option(
        None, flag="--no-augmented-negatives", switch=False,
        help="placement/fitting: do not add applicable-but-not-possible negatives")
    sampler: str = option("natural", choices=POOL_WEIGHTS,
                          help="inside each label class, natural: draw trials uniformly (each scene category "
                               "at its natural share, every positive replayed equally often); category-"
                               "balanced: draw a scene category uniformly first (the recipe before) "
                               "(default %(default)s)")
    ema_decay: float = option(0.999, help="decay of the exponential moving average of the weights that "
                                          "validation scores and the checkpoints hold; 0: the last weights "
                                          "(default %(default)s)")
    bn_recompute: int = option(0, metavar="N",
                               help="recompute the BatchNorm statistics of the validated and saved weights "
                                    "over N training batches before each validation and save (default "
                                    "%(default)s: off)")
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
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {self.lr_schedule!r}")
        if not 0 <= self.lr_min <= self.lr:
            raise ValueError(f"lr_min must be in [0, lr={self.lr}], got {self.lr_min}")
        if self.lr_horizon is not None and self.lr_horizon < 1:
            raise ValueError(f"lr_horizon must be >= 1, got {self.lr_horizon}")
        if not 0 <= self.lr_warmup < self.schedule_horizon:
            raise ValueError(f"lr_warmup must be in [0, {self.schedule_horizon}) (the schedule's horizon), "
                             f"got {self.lr_warmup}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1) (0: no averaging), got {self.ema_decay}")
        if self.bn_recompute < 0:
            raise ValueError(f"bn_recompute must be >= 0, got {self.bn_recompute}")
        if self.sampler not in POOL_WEIGHTS:
            raise ValueError(f"sampler must be one of {', '.join(POOL_WEIGHTS)}, got {self.sampler!r}")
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

    @property
    def schedule_horizon(self) -> int:
        """The step the cosine schedule reaches ``lr_min`` (``lr_horizon``, else ``steps``)."""
        return self.steps if self.lr_horizon is None else self.lr_horizon

    @property
    def weights_kind(self) -> str:
        """What the checkpoints hold: ``ema`` (the moving average) or ``last`` (the live weights)."""
        return "ema" if self.ema_decay > 0 else "last"

    def to_dict(self) -> dict:
        """JSON-able dict (round-trips through :meth:`from_dict`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        """The config of :meth:`to_dict`; a stored config from before the recipe fields gets
        :data:`LEGACY_RECIPE` for those it lacks (its old ``category_balanced`` switch maps to
        ``sampler``: true ``category-balanced``; false drew each pool uniformly, which is ``natural``)."""
        data = stored_recipe(data)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown training config keys: {', '.join(sorted(unknown))}")
        return cls(**data)


def stored_recipe(data: dict) -> dict:
    """A stored ``train_config`` dict with :data:`LEGACY_RECIPE` filled in where it predates a
    recipe field (an old ``category_balanced`` switch becomes ``sampler``)."""
    data = dict(data)
    if "category_balanced" in data and "sampler" not in data:
        data["sampler"] = "category-balanced" if data.pop("category_balanced") else "natural"
    return {**LEGACY_RECIPE, **data}
