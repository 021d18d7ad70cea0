"""Test-wide settings (ROS and Ray traffic stays on loopback; docs/architecture.md) and the
fixtures that several test files share."""

import os

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
_profile = os.path.join(os.path.dirname(__file__), "..", "config", "fastdds_profile.xml")
if os.path.exists(_profile):
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", os.path.abspath(_profile))


@pytest.fixture
def one_torch_thread():
    """One intra-op torch thread for the test, restored afterwards.

    On a shared 2-core machine two intra-op threads thrash (model tests ran 10x slower,
    measured).  Use with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``.
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_preset():
    """A few-point network preset with the paper's layer widths, so model tests take seconds:
    192 scene points (set abstractions 48/24/12/6 centres, 8 neighbours), 48 object points
    (24/8 centres), 24 seeds.  (``o2o_core.benchmarks.inference.TINY`` is the larger tiny
    preset of the inference benchmark and its tests.)"""
    from o2o_core.models import Preset

    return Preset("tiny", n_scene=192, n_object=48, n_seeds=24, scene_npoints=(48, 24, 12, 6),
                  scene_nsample=8, object_npoints=(24, 8), object_nsample=8)


@pytest.fixture(scope="session")
def lib():
    """The procedural asset library (sim_datagen.assets), shared by the environment tests."""
    from sim_datagen.assets import AssetLibrary
    return AssetLibrary()
