"""Network size presets.

``paper`` is the configuration of the paper's appendix and reference code:
n = 10000 scene points, m = 1000 object points, k = 1000 seeds, f = 128; scene
SA centres 1024/256/64/16 with radii 0.1/0.2/0.4/0.8 m and 32 samples each (reference
``PointNet2SemSegSSG``); object SA centres 512/128/global with 64 samples.

Object-encoder radii.  The reference uses 0.2/0.4 for the object, but its objects live in
its own scene units; ours are metric and an acting object is ~0.1-0.4 m across, so a
0.2 m ball already covers most of a mug.  We scale the two object radii to 0.05/0.1 m:
the first level sees parts (a handle, a rim: ~5 cm), the second roughly half an object,
the third is global — the same coverage ratios the scene encoder has relative to a ~1 m
table scene.

``small`` (CPU training on the 2-core development machine) keeps every layer width of
the paper (same architecture, only point counts shrink).  Why these counts: at the
paper's widths a forward pass costs ~8 MFLOP per scene point and the whole-resolution
FP/fc layers dominate, so n sets the price.  With n = 2048, m = 256 a batch-32 step is
~50 GFLOP (forward + backward), ~1 s at this machine's ~60 GFLOP/s even when idle; we
halve both: n = 1024 scene points (~3 cm spacing on a 1 m table), m = 128 object points
(~2-3 cm on a 20 cm object), about 24 GFLOP per batch-32 step.  Scene SA centres
256/64/16/4 (the paper's ratios ~n/10, /4, /4, /4, rounded to powers of two), 16 samples
per ball (a 0.1 m ball holds ~30-40 of the 1024 points, so 32 samples would mostly be
repeats), the same metric radii; object SA centres 64/16/global with 16 samples (a 5 cm
ball holds ~10-15 of 128 points); k = 256 seeds for the whole-scene heatmap.
Measure the step with ``python -m o2o_core.benchmarks.network``.

Grouping.  ``paper`` and ``small`` group each set-abstraction centre's K *nearest* points
(clipped to the radius): the shipped weights were trained so, and these presets keep it.
``small-ball`` (the small sizes) and ``reference`` (the paper's sizes) use PointNet++'s
ball query, the reference's grouping, with radii scaled to our metric scans (docs/network.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

#: Set-abstraction groupings: k nearest clipped to the radius, or PointNet++'s ball query.
GROUPINGS = ("knn", "ball")


@dataclass(frozen=True)
class Preset:
    """Sizes of one network configuration (all point counts per cloud).

    Attributes:
        name: preset name, recorded in checkpoints.
        n_scene, n_object: scene / object points the network is trained with (m, n).
        n_seeds: k, FPS seeds for the whole-scene heatmap.
        feat_dim: f = f1 = f2 = fg = f3, per-point and global feature width.
        scene_npoints, scene_radii, scene_nsample: Enc_scene set-abstraction levels.
        object_npoints, object_radii, object_nsample: Enc_object levels before the global one.
        idw_t: neighbours of the eq.-1 interpolation.
        grouping: how a set abstraction picks each centre's neighbours (:data:`GROUPINGS`):
            ``"knn"``, the ``nsample`` nearest points, those beyond the level's radius
            replaced by the nearest (:func:`o2o_core.ops.nearest_in_radius`; every preset
            trained before ball grouping existed, the shipped weights included), or
            ``"ball"``, PointNet++'s ball query: the first ``nsample`` points inside the
            radius (:func:`o2o_core.ops.ball_query`).  A preset dict without the key (a
            checkpoint from before) is ``"knn"``.
    """

    name: str
    n_scene: int
    n_object: int
    n_seeds: int
    feat_dim: int = 128
    scene_npoints: tuple[int, ...] = (1024, 256, 64, 16)
    scene_radii: tuple[float, ...] = (0.1, 0.2, 0.4, 0.8)
    scene_nsample: int = 32
    object_npoints: tuple[int, ...] = (512, 128)
    object_radii: tuple[float, ...] = (0.05, 0.1)
    object_nsample: int = 64
    idw_t: int = 3
    grouping: str = "knn"

    def __post_init__(self):
        if self.grouping not in GROUPINGS:
            raise ValueError(f"unknown grouping {self.grouping!r}; expected one of {', '.join(GROUPINGS)}")
        if len(self.scene_npoints) != 4 or len(self.scene_radii) != 4:
            raise ValueError("scene_npoints and scene_radii need 4 levels (the paper's Enc_scene)")
        if len(self.object_npoints) != 2 or len(self.object_radii) != 2:
            raise ValueError("object_npoints and object_radii need 2 levels (plus the global one)")
        for name in ("n_scene", "n_object", "n_seeds", "feat_dim", "scene_nsample", "object_nsample", "idw_t"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"preset {name} must be >= 1")

    def to_dict(self) -> dict:
        """JSON-able dict (tuples become lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> Preset:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown preset fields: {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


#: Radii of the ball-grouped presets: the reference's (scene 0.1/0.2/0.4/0.8, object
#: 0.2/0.4 in its units) scaled by how large our scans and acting objects are against its
#: (docs/network.md, "Grouping": x0.85 for the table scenes, x0.83 for the objects).
BALL_SCENE_RADII = (0.085, 0.17, 0.34, 0.68)
BALL_OBJECT_RADII = (0.17, 0.33)

PRESETS: dict[str, Preset] = {
    "paper": Preset("paper", n_scene=10000, n_object=1000, n_seeds=1000),
    "small": Preset("small", n_scene=1024, n_object=128, n_seeds=256,
                    scene_npoints=(256, 64, 16, 4), scene_nsample=16,
                    object_npoints=(64, 16), object_nsample=16),
    # the small sizes with PointNet++ grouping: ball query, radii relative to the scale
    "small-ball": Preset("small-ball", n_scene=1024, n_object=128, n_seeds=256,
                         scene_npoints=(256, 64, 16, 4), scene_radii=BALL_SCENE_RADII, scene_nsample=16,
                         object_npoints=(64, 16), object_radii=BALL_OBJECT_RADII, object_nsample=16,
                         grouping="ball"),
    # the reference network: paper sizes (10 000 / 1 000 points, 32 / 64 samples), ball query
    "reference": Preset("reference", n_scene=10000, n_object=1000, n_seeds=1000,
                        scene_radii=BALL_SCENE_RADII, object_radii=BALL_OBJECT_RADII, grouping="ball"),
}


def get_preset(preset: str | Preset | dict) -> Preset:
    """A :class:`Preset` from its name, itself, or its dict form."""
    if isinstance(preset, Preset):
        return preset
    if isinstance(preset, dict):
        return Preset.from_dict(preset)
    try:
        return PRESETS[preset]
    except (KeyError, TypeError):
        raise ValueError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}") from None
