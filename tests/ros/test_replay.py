"""Bag replay without ROS: the bag reader/writer (o2o_afford_ros/tools/bag.py), the replay's topic
plan and pacing core (o2o_afford_ros/tools/replay.py, with a fake clock) and ``o2o replay --offline``
(o2o_afford_ros/tools/replay_offline.py) on a small bag written by tests/helpers/bag_fixtures.py.
The round trip through a running node is tests/ros/test_replay_ros.py."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from helpers import bag_fixtures as bf
from helpers.node_process import seeded_checkpoint

from o2o_afford_ros.tools import bag as bagio
from o2o_afford_ros.tools import replay, replay_offline

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    return bf.record(tmp_path_factory.mktemp("bag") / "run1")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    return seeded_checkpoint(tmp_path_factory.mktemp("weights"), "placement")


def _mcap_file(folder: Path) -> Path:
    return next(folder.glob("*.mcap"))


# ------------------------------------------------------------------ reading and writing
@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "mcap-file"])
def test_bag_round_trip(tmp_path, storage):
    rec = bf.record(tmp_path / "b", "sqlite3" if storage == "sqlite3" else "mcap")
    path = _mcap_file(rec.path) if storage == "mcap-file" else rec.path
    info = bagio.info(path)
    assert info.topics == {"/scene_cloud": (bagio.POINTCLOUD2, 4), "/object_cloud": (bagio.POINTCLOUD2, 1),
                           "/tf": (bagio.TFMESSAGE, rec.n_tf), "/tf_static": (bagio.TFMESSAGE, 1)}
    assert (info.start_ns, info.end_ns) == (bf.EPOCH_NS, rec.scene_times[-1])
    scenes = list(bagio.read(path, ["/scene_cloud"]))
    assert [r.time_ns for r in scenes] == rec.scene_times
    from o2o_afford_ros.pointcloud2 import read_xyz

    for r, xyz, stamp in zip(scenes, rec.scenes, rec.scene_stamps):
        msg = bagio.deserialize(r)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
        np.testing.assert_array_equal(read_xyz(msg)[0], xyz)
    times = [r.time_ns for r in bagio.read(path, ["/scene_cloud", "/tf", "/object_cloud", "/tf_static"])]
    assert times == sorted(times) and len(times) == 4 + 1 + 1 + rec.n_tf


def test_read_window_and_prelude(recorded):
    lo, hi = bagio.window(bagio.info(recorded.path), start_s=1.0, duration_s=2.5)
    assert (lo, hi) == (bf.EPOCH_NS + 10**9, bf.EPOCH_NS + 35 * 10**8)
    got = [r.time_ns for r in bagio.read(recorded.path, ["/scene_cloud"], lo, hi)]
    assert got == recorded.scene_times[1:3]  # 2.0 s and 3.5 s: both ends inclusive
    pre = bagio.prelude(recorded.path, lo, keep_all=["/tf_static"], keep_last=["/object_cloud"])
    assert [(r.topic, r.time_ns) for r in pre] == [("/tf_static", bf.EPOCH_NS),
                                                  ("/object_cloud", recorded.object_time)]
    assert bagio.prelude(recorded.path, bf.EPOCH_NS, ["/tf_static"], ["/object_cloud"]) == []


def test_prelude_keeps_only_the_last_object(tmp_path):
    rec = bagio.BagRecord
    obj = [rec("/object_cloud", bagio.POINTCLOUD2, bf.EPOCH_NS + i, bf.cloud_cdr(
        np.full((10, 3), i, np.float32), "base_link", bf.EPOCH_NS + i)) for i in (1, 2, 3)]
    bagio.write(tmp_path / "b", obj, "sqlite3")
    pre = bagio.prelude(tmp_path / "b", bf.EPOCH_NS + 3, keep_last=["/object_cloud"])
    assert [r.time_ns for r in pre] == [bf.EPOCH_NS + 2]


def test_bad_bags_and_windows(tmp_path, recorded):
    with pytest.raises(bagio.BagError, match="no such bag"):
        bagio.info(tmp_path / "missing")
    (tmp_path / "x.txt").write_text("no bag")
    with pytest.raises(bagio.BagError, match="folder or a .mcap"):
        bagio.info(tmp_path / "x.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(bagio.BagError, match="cannot read bag"):
        bagio.info(tmp_path / "empty")
    info = bagio.info(recorded.path)
    with pytest.raises(bagio.BagError, match="past the bag's end"):
        bagio.window(info, start_s=6.0)
    with pytest.raises(bagio.BagError, match="--duration > 0"):
        bagio.window(info, duration_s=0.0)


def test_pick_cloud_topic(recorded):
    info = bagio.info(recorded.path)
    assert bagio.pick_cloud_topic(info, "auto", "scene_cloud") == "/scene_cloud"
    assert bagio.pick_cloud_topic(info, "auto", "object_cloud") == "/object_cloud"
    assert bagio.pick_cloud_topic(info, "", "object_cloud") is None
    assert bagio.pick_cloud_topic(info, "/object_cloud", "scene_cloud") == "/object_cloud"
    with pytest.raises(bagio.BagError, match="no topic '/nope'"):
        bagio.pick_cloud_topic(info, "/nope", "scene_cloud")
    with pytest.raises(bagio.BagError, match="not sensor_msgs/msg/PointCloud2"):
        bagio.pick_cloud_topic(info, "/tf", "scene_cloud")
    other = bagio.BagInfo(info.path, {"/camera/points": (bagio.POINTCLOUD2, 3),
                                      "/held": (bagio.POINTCLOUD2, 1)}, 0, 1)
    # not named: the scene is the one cloud left once the object topic is excluded
    assert bagio.pick_cloud_topic(other, "auto", "scene_cloud", exclude=["/held"]) == "/camera/points"
    assert bagio.pick_cloud_topic(other, "auto", "scene_cloud") is None
    two = bagio.BagInfo(info.path, {"/a/scene_cloud": (bagio.POINTCLOUD2, 1),
                                    "/b/scene_cloud": (bagio.POINTCLOUD2, 1)}, 0, 1)
    with pytest.raises(bagio.BagError, match="several scene_cloud"):
        bagio.pick_cloud_topic(two, "auto", "scene_cloud")


# ------------------------------------------------------------------ topic plan and pacing
def test_plan_topics(recorded):
    info = bagio.info(recorded.path)
    plan = {t.name: t for t in replay.plan_topics(info, "/object_cloud", {"/scene_cloud": "/ns/scene_cloud"})}
    assert set(plan) == {"/scene_cloud", "/object_cloud", "/tf", "/tf_static"}
    assert plan["/scene_cloud"].out == "/ns/scene_cloud" and not plan["/scene_cloud"].latched
    assert plan["/object_cloud"].latched and plan["/object_cloud"].out == "/object_cloud"
    assert plan["/tf_static"].latched and plan["/tf_static"].depth == 1
    assert not plan["/tf"].latched and plan["/tf"].depth == 100
    with pytest.raises(bagio.BagError, match="does not have: /camera"):
        replay.plan_topics(info, None, {"/camera": "/x"})
    with pytest.raises(bagio.BagError, match="two topics would publish on one name"):
        replay.plan_topics(info, None, {"/scene_cloud": "/object_cloud"})
    assert replay.parse_remaps(["/a:=/b/c"]) == {"/a": "/b/c"}
    with pytest.raises(ValueError, match="FROM:=TO"):
        replay.parse_remaps(["/a=/b"])


class FakeClock:
    """A wall clock that only moves when slept on (plus ``cost`` s per publish)."""

    def __init__(self, cost: float = 0.0):
        self.t, self.cost = 100.0, cost
        self.messages: list[tuple[float, str, int]] = []
        self.ticks: list[tuple[float, int]] = []

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        assert s > 0
        self.t += s

    def publish(self, rec) -> None:
        self.messages.append((self.t, rec.topic, rec.time_ns))
        self.t += self.cost

    def publish_clock(self, ns: int) -> None:
        self.ticks.append((self.t, ns))


def _records(times_s, topic="/scene_cloud"):
    return [bagio.BagRecord(topic, bagio.POINTCLOUD2, bf.EPOCH_NS + round(s * 1e9), b"") for s in times_s]


@pytest.mark.parametrize("rate", [1.0, 2.0, 0.5])
def test_play_paces_messages_and_clock(rate):
    clock = FakeClock()
    recs = _records([0.0, 0.25, 1.0, 1.0, 2.5])
    stats = replay.play(lambda: iter(recs), [], bf.EPOCH_NS, clock.publish, clock.publish_clock,
                        rate=rate, clock_hz=10.0, now=clock.now, sleep=clock.sleep)
    # each message at (t - lo) / rate wall seconds after the start, in bag order
    offsets = [m[0] - 100.0 for m in clock.messages]
    np.testing.assert_allclose(offsets, [0.0, 0.25 / rate, 1.0 / rate, 1.0 / rate, 2.5 / rate], atol=1e-9)
    assert [m[2] for m in clock.messages] == [r.time_ns for r in recs]
    # /clock: bag time, never decreasing, the message's own time just before each message,
    # and ticks at 10 Hz of wall time in between, at lo + elapsed * rate
    values = [ns for _, ns in clock.ticks]
    assert values == sorted(values) and values[0] == bf.EPOCH_NS
    for wall, _, ns in clock.messages:
        assert (wall, ns) in clock.ticks
    between = [(w, ns) for w, ns in clock.ticks if ns not in {r.time_ns for r in recs}]
    for w, ns in between:
        assert ns - bf.EPOCH_NS == pytest.approx((w - 100.0) * rate * 1e9, abs=10)
    walls = [w for w, _ in clock.ticks]
    assert max(np.diff(walls)) <= 0.1 + 1e-9  # at least every 1 / clock_hz wall seconds
    assert len(between) >= 2.5 / rate * 10 - len(recs) - 1
    assert stats.published == {"/scene_cloud": 5} and stats.loops == 1
    assert stats.wall_s == pytest.approx(2.5 / rate) and stats.bag_s == pytest.approx(2.5)
    assert max(stats.late_ms) == 0.0


def test_play_prelude_loops_and_lateness():
    clock = FakeClock(cost=0.3)  # each publish takes 0.3 s: the replay falls behind
    pre = _records([-1.0], "/object_cloud")
    recs = _records([0.0, 0.1, 0.2])
    stats = replay.play(lambda: iter(recs), pre, bf.EPOCH_NS, clock.publish, clock.publish_clock,
                        clock_hz=0.0, loops=2, now=clock.now, sleep=clock.sleep)
    topics = [m[1] for m in clock.messages]
    assert topics == ["/object_cloud", "/scene_cloud", "/scene_cloud", "/scene_cloud"] * 2
    # the clock jumps back to the window start at each loop, as ros2 bag play --loop
    assert [ns for _, ns in clock.ticks].count(bf.EPOCH_NS) == 4  # loop start + first message, twice
    assert stats.loops == 2 and stats.published == {"/object_cloud": 2, "/scene_cloud": 6}
    assert max(stats.late_ms) > 200 and stats.late_max_ms == max(stats.late_ms)  # measured, not hidden
    with pytest.raises(ValueError, match="--rate"):
        replay.play(lambda: iter(recs), [], 0, clock.publish, clock.publish_clock, rate=0.0)


# ------------------------------------------------------------------ offline mode
def _stamp_ns(c):
    return c["stamp"]["sec"] * 10**9 + c["stamp"]["nanosec"]


def test_offline_one_result_per_scene_cloud(recorded, weights, tmp_path):
    out = tmp_path / "out"
    index = replay_offline.run(recorded.path, out, "placement", weights, progress=False)
    assert replay_offline.load(out)[0] == json.loads(json.dumps(index))  # the file holds what run returned
    index, arrays = replay_offline.load(out)
    clouds = index["clouds"]
    assert [c["status"] for c in clouds] == ["ok"] * 4
    assert [_stamp_ns(c) for c in clouds] == recorded.scene_stamps
    assert [c["bag_time_ns"] for c in clouds] == recorded.scene_times
    assert sorted(p.name for p in (out / "clouds").iterdir()) == [f"{i:06d}.npz" for i in range(4)]
    for c, xyz in zip(clouds, recorded.scenes):
        a = arrays[c["index"]]
        assert int(a["stamp_ns"]) == _stamp_ns(c)
        np.testing.assert_array_equal(a["xyz"], xyz)
        assert a["heat"].shape == (len(xyz),) and ((a["heat"] >= 0) & (a["heat"] <= 1)).all()
        assert len(c["suggestions"]) == len(a["score"]) == 5  # the node's top_k default
        assert [s["point_index"] for s in c["suggestions"]] == a["point_index"].tolist()
        assert c["object_time_ns"] == recorded.object_time
    assert index["parameters"]["input_to_gravity"] == [0.0] * 6 and index["object_topic"] == "/object_cloud"


def test_offline_window_object_before_it_and_no_object(tmp_path, weights):
    # a scene before any object cloud: the node's no_object; a window that starts after the
    # object cloud still uses it (prelude)
    rec = bf.record(tmp_path / "b", "sqlite3", scene_at_s=(0.0, 1.0, 2.0), object_at_s=0.5, n_points=400)
    index = replay_offline.run(rec.path, tmp_path / "all", "placement", weights, progress=False)
    assert [c["status"] for c in index["clouds"]] == ["no_object", "ok", "ok"]
    assert [_stamp_ns(c) for c in index["clouds"]] == rec.scene_stamps
    late = replay_offline.run(rec.path, tmp_path / "late", "placement", weights, start_s=0.9,
                              duration_s=0.5, progress=False, overrides={"top_k": 2})
    assert [c["bag_time_ns"] for c in late["clouds"]] == rec.scene_times[1:2]
    assert late["clouds"][0]["status"] == "ok" and len(late["clouds"][0]["suggestions"]) == 2
    assert late["clouds"][0]["object_time_ns"] == rec.object_time


def test_offline_node_values():
    values = replay_offline.node_values("fitting", "", {"top_k": 3, "min_score": 0})
    assert values["task"] == "fitting" and values["top_k"] == 3 and values["min_score"] == 0.0
    with pytest.raises(ValueError, match="unknown node parameter"):
        replay_offline.node_values("placement", "", {"nope": 1})
    with pytest.raises(ValueError, match="top_k must be in"):
        replay_offline.node_values("placement", "", {"top_k": 0})
    assert replay_offline.parse_param("input_to_gravity:=[0, 0, 0, 1.57, 0, 0]") == \
        ("input_to_gravity", [0, 0, 0, 1.57, 0, 0])


def test_offline_cli_without_rclpy(recorded, weights, tmp_path):
    """`o2o replay --offline` end to end in its own process, which never imports rclpy."""
    code = ("import sys; from o2o_core.cli import main; rc = main(sys.argv[1:]); "
            "print('RCLPY', 'rclpy' in sys.modules); sys.exit(rc)")
    out = tmp_path / "cli"
    proc = subprocess.run([sys.executable, "-c", code, "replay", str(recorded.path), "--offline",
                           "--task", "placement", "--weights", weights, "--out", str(out),
                           "--param", "top_k:=2"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "RCLPY False" in proc.stdout and "4 of 4 scene clouds" in proc.stdout
    index = json.loads((out / "results.json").read_text())
    assert [_stamp_ns(c) for c in index["clouds"]] == recorded.scene_stamps
    assert all(len(c["suggestions"]) == 2 for c in index["clouds"])
    bad = subprocess.run([sys.executable, "-m", "o2o_core.cli", "replay", str(recorded.path), "--offline",
                          "--loop"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert bad.returncode == 2 and "are for the ROS mode" in bad.stderr


def test_default_out_is_beside_the_bag(recorded):
    assert replay_offline.default_out(recorded.path, "placement") == \
        recorded.path.with_name("run1.affordance-placement")
    f = _mcap_file(recorded.path)
    assert replay_offline.default_out(f, "fitting") == f.with_name(f.stem + ".affordance-fitting")
