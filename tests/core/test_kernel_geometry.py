"""Conv_object sees geometry: the object kernel placed at a query point reads the scene there.

Scene (cambase, metres): a shelf board (z = 0, 1 cm grid) with three vertical boards
making a *narrow* gap (14 cm) and a *wide* gap (70 cm); the acting object is a
20 x 20 x 10 cm box (placement: its bottom 1 cm above the query).  One query point on the
board in the middle of each gap.  In the narrow gap the box's sides reach into the walls;
in the wide gap every kernel point is closest to the board.

Scene features are made by construction so that only geometry can tell the queries
apart: every board point carries one feature vector ``a``, every wall point another,
``b`` (F_S [1, n, f]).  Both queries are board points, so F_S(p) = ``a`` at both, and
their 3-NN lie on the board too.  Hence:

* with the kernel placed at the query (the model's own ``score``), Conv_object at the two
  queries differs: the narrow gap's kernel interpolates wall features;
* with the object's points *not* placed at the query (every kernel point at p itself, or
  the kernel put at one fixed place for both queries), Conv_object sees only F_S at p or
  the same points for both, so "stop differing" means equal to float rounding;
* a kernel that ignores the placement (monkeypatched: no object offsets, or no scene
  input) fails the first check, shown by running it (the last test).

The same holds for the fast inference kernel (FastKernelScorer), which must also equal the
model's module on these inputs.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from o2o_core.benchmarks.random_model import randomised_model
from o2o_core.inference.fast_kernel import FastKernelScorer, block_queries
from o2o_core.inference.three_nn import idw_from_distances, three_nn_brute
from o2o_core.models import AffordanceModel

pytestmark = pytest.mark.usefixtures("one_torch_thread")

STEP = 0.01                  # scene grid spacing
BOX = (0.2, 0.2, 0.1)        # acting object size
WALLS_X = (0.0, 0.14, 0.84)  # narrow gap 0.14 < 0.2 < wide gap 0.70
#: Conv_object features at the two queries must differ by at least this, relative.
MARGIN = 0.05


def _grid(*axes):
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def shelf_scene() -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(xyz [n, 3] float32, is_wall [n] bool, (narrow query row, wide query row))."""
    xs = np.round(np.arange(0.0, 0.84 + STEP / 2, STEP), 4)
    ys = np.round(np.arange(-0.2, 0.2 + STEP / 2, STEP), 4)
    zs = np.round(np.arange(STEP, 0.3 + STEP / 2, STEP), 4)
    board = _grid(xs, ys, [0.0])
    walls = np.concatenate([_grid([x], ys, zs) for x in WALLS_X])
    xyz = np.concatenate([board, walls]).astype(np.float32)
    is_wall = np.r_[np.zeros(len(board), bool), np.ones(len(walls), bool)]
    mids = [(WALLS_X[0] + WALLS_X[1]) / 2, (WALLS_X[1] + WALLS_X[2]) / 2]
    rows = tuple(int(np.argmin(np.abs(board - [x, 0.0, 0.0]).sum(1))) for x in mids)
    return xyz, is_wall, rows


def box_cloud(m: int = 128, seed: int = 0) -> np.ndarray:
    """Points on the surface of a BOX-sized box (any position: the model box-centres it)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.5, 0.5, (m, 3))
    face = rng.integers(0, 3, m)
    pts[np.arange(m), face] = np.sign(rng.uniform(-1, 1, m)) * 0.5
    return (pts * BOX + [0.3, -0.4, 0.2]).astype(np.float32)


@pytest.fixture(scope="module")
def setup():
    xyz, is_wall, rows = shelf_scene()
    model = randomised_model("ours", "small", "placement", seed=0)
    gen = torch.Generator().manual_seed(7)
    a, b = torch.randn(2, model.scene_encoder.out_dim, generator=gen)
    feats = torch.where(torch.from_numpy(is_wall)[:, None], b, a)[None]          # [1, n, f]
    scene = torch.from_numpy(xyz)[None]
    obj = torch.from_numpy(box_cloud())[None]
    with torch.no_grad():
        obj_feats, obj_global = model.encode_object(obj)
    return model, scene, feats, obj, obj_feats, obj_global, torch.tensor([rows])


def kernel_features(model, scene, feats, obj, obj_feats, obj_global, query) -> torch.Tensor:
    """Conv_object output [q, 128] inside the model's own ``score`` (captured by a hook)."""
    seen = []
    handle = model.kernel_conv.register_forward_hook(lambda _m, _i, out: seen.append(out))
    try:
        with torch.no_grad():
            model.score(scene, feats, obj, obj_feats, obj_global, query)
    finally:
        handle.remove()
    return seen[0][0]


def fast_kernel_features(model, scene, feats, obj, obj_feats, obj_global, query) -> torch.Tensor:
    """The same through the fast inference kernel (folded BN, split first layer), [q, 128]."""
    scorer = FastKernelScorer(model.kernel_conv, seed_chunk=1)
    centred = scene[0] - model.scene_center(scene)[0]
    base = model.kernel_base(obj)                                                # [1, m, 3]

    def neighbours(kernel_base_y, seeds, _y, _rows):
        idx, dist = three_nn_brute(block_queries(kernel_base_y, seeds), centred, model.preset.idw_t)
        return idx, idw_from_distances(dist)

    return scorer.pooled(scorer.scene_half(feats[0]), scorer.object_half(obj_feats), base,
                         centred[query[0]], neighbours)[0]


def relative_difference(k: torch.Tensor) -> float:
    return float((k[0] - k[1]).norm() / torch.maximum(k[0].norm(), k[1].norm()))


def test_the_construction():
    """Both queries are board points whose 3-NN are board points; the box fits only one gap."""
    xyz, is_wall, rows = shelf_scene()
    d = np.linalg.norm(xyz[None, list(rows)] - xyz[:, None], axis=-1)
    assert not is_wall[list(rows)].any() and not is_wall[np.argsort(d, axis=0)[:3]].any()
    assert WALLS_X[1] - WALLS_X[0] < BOX[0] < WALLS_X[2] - WALLS_X[1]
    obj = box_cloud()
    assert np.allclose(obj.max(0) - obj.min(0), BOX, atol=0.02)


@pytest.mark.parametrize("path", [kernel_features, fast_kernel_features])
def test_kernel_features_differ_between_the_narrow_and_the_wide_gap(setup, path):
    k = path(*setup)
    assert relative_difference(k) > MARGIN


def test_fast_kernel_equals_the_model_module(setup):
    torch.testing.assert_close(fast_kernel_features(*setup), kernel_features(*setup), rtol=1e-4, atol=1e-4)


def test_kernel_features_stop_differing_without_the_placement(setup, monkeypatch):
    model, scene, feats, obj, obj_feats, obj_global, query = setup
    with monkeypatch.context() as patch:        # every object point at the query point itself
        patch.setattr(model, "kernel_base", lambda o: torch.zeros_like(model.kernel_points(o)))
        collapsed = kernel_features(*setup)
    torch.testing.assert_close(collapsed[0], collapsed[1], rtol=0, atol=1e-6)
    # the kernel placed at one fixed place (the wide gap's query) for both queries
    fixed = kernel_features(model, scene, feats, obj, obj_feats, obj_global, query[:, 1:]).expand(2, -1)
    torch.testing.assert_close(fixed[0], fixed[1], rtol=0, atol=0)
    placed = kernel_features(*setup)
    torch.testing.assert_close(placed[1], fixed[1], rtol=1e-6, atol=1e-6)   # the wide gap sees board only
    assert relative_difference(torch.stack([placed[0], fixed[0]])) > MARGIN


@pytest.mark.parametrize("broken", ["no object offsets", "no scene input"])
def test_the_check_fails_on_a_kernel_that_ignores_the_placement(setup, monkeypatch, broken):
    model = setup[0]
    if broken == "no object offsets":          # kernel points not moved by the object's shape
        monkeypatch.setattr(AffordanceModel, "kernel_base",
                            lambda self, o: torch.zeros_like(self.kernel_points(o)))
    else:                                       # Conv_object blind to the interpolated scene
        real = type(model.kernel_conv).forward
        monkeypatch.setattr(type(model.kernel_conv), "forward",
                            lambda self, s, o: real(self, torch.zeros_like(s), o))
    assert not relative_difference(kernel_features(*setup)) > MARGIN
