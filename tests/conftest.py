"""Test-wide settings: ROS and Ray traffic stays on loopback (docs/architecture.md)."""

import os

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
_profile = os.path.join(os.path.dirname(__file__), "..", "config", "fastdds_profile.xml")
if os.path.exists(_profile):
    os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", os.path.abspath(_profile))


@pytest.fixture(scope="session")
def lib():
    """The procedural asset library (sim_datagen.assets), shared by the environment tests."""
    from sim_datagen.assets import AssetLibrary
    return AssetLibrary()
