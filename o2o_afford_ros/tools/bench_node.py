"""The node under a camera stream (``o2o bench-node``; a benchmark, not a test).

Runs the affordance node as its own process (its defaults, ``trigger=topic``, the shipped
weights or ``--weights``) and, from this second process, publishes one fixed scene cloud on
``scene_cloud`` at a fixed rate, the acting object latched on ``object_cloud``; it records
every ``affordance_cloud`` answer.  One *phase* per (points, rate, malformed) cell, in order;
each phase measures:

- **answers/s**: answers whose stamp is one of the phase's published clouds, per second of
  publishing;
- **latency**: publish of a cloud -> arrival of the answer about it (median, p95, max; ms);
- **behind**: for each answer, how many newer clouds had been published when it arrived
  (median / max), and the same in *answer periods* (``behind * answer rate / input rate``:
  how many answers ago the newest cloud would have been answered);
- **memory**: the node's RSS (``/proc/<pid>/status``) sampled twice a second; growth in %
  from the phase's second quarter to its last (medians of the samples in each);
- the node's own counters over the phase (received, dropped, rejected; /diagnostics).

Reference: the node at 2 Hz answers every cloud; its median latency there, ``L2``, makes
``1 / L2`` the rate the node can answer at.  Goals (per cloud size, against that size's
2 Hz phase): answers/s >= 0.8 / L2; p95 latency <= 2 x L2; behind <= 2 answer periods;
memory growth < 2 %.

Scenes: the shipped placement demo scan (o2o_afford_ros/demo/data, ~10 000 points, xyz only as
a depth camera publishes it; ``--normals`` sends its normals too).  A larger cloud
(``--large-points``, e.g. 100 000) repeats that scan with a seeded millimetre jitter, so the
node down-samples it to ``max_scene_points`` as it would a dense camera's cloud.  A malformed
cloud (``--malformed-every N``: every Nth publish) is the same message with its data cut
short by one point, which the node must reject.

Prints a markdown table, then one JSON line (the last line); ``--out`` also writes the JSON.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

#: Goals (module docstring).
RATE_GOAL, LATENCY_GOAL, BEHIND_GOAL, MEMORY_GOAL_PCT = 0.8, 2.0, 2.0, 2.0


@dataclass(frozen=True)
class Phase:
    """One stream: ``rate_hz`` for ``duration_s`` of ``points``-point clouds; every
    ``malformed_every``-th publish malformed (0: none)."""

    points: int
    rate_hz: float
    duration_s: float
    malformed_every: int = 0

    @property
    def label(self) -> str:
        bad = f", every {self.malformed_every}th malformed" if self.malformed_every else ""
        return f"{self.points} pts, {self.rate_hz:g} Hz{bad} ({self.duration_s:g} s)"


def default_phases(duration_s: float, large_points: int, malformed_every: int,
                   base_points: int) -> list[Phase]:
    """The issue-style table: 2, 10, 30 Hz, 30 Hz with malformed clouds (2x as long),
    then the large cloud at 2 and 10 Hz (none when ``large_points`` is 0)."""
    phases = [Phase(base_points, 2.0, duration_s), Phase(base_points, 10.0, duration_s),
              Phase(base_points, 30.0, duration_s)]
    if malformed_every:
        phases.append(Phase(base_points, 30.0, 2 * duration_s, malformed_every))
    if large_points:
        phases += [Phase(large_points, 2.0, duration_s), Phase(large_points, 10.0, duration_s)]
    return phases


def rss_mb(pid: int) -> float:
    """Resident set size of process ``pid`` in MB (NaN when it cannot be read)."""
    try:
        with open(f"/proc/{pid}/status") as handle:
            for line in handle:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def enlarge(xyz: np.ndarray, points: int, seed: int = 0) -> np.ndarray:
    """[n, 3] scan -> [points, 3] f32: the scan repeated with a seeded ~1 mm jitter."""
    xyz = np.asarray(xyz, np.float32)
    if points <= len(xyz):
        return xyz[:points].copy()
    rng = np.random.default_rng(seed)
    idx = np.resize(np.arange(len(xyz)), points)
    return (xyz[idx] + rng.normal(0.0, 1e-3, (points, 3))).astype(np.float32)


def malformed_copy(msg):
    """A copy of PointCloud2 ``msg`` whose data is one point short (the node must reject it)."""
    from sensor_msgs.msg import PointCloud2

    bad = PointCloud2(header=msg.header, height=msg.height, width=msg.width, fields=msg.fields,
                      is_bigendian=msg.is_bigendian, point_step=msg.point_step,
                      row_step=msg.row_step, is_dense=msg.is_dense)
    bad.data = bytes(msg.data)[: -msg.point_step]
    return bad


def phase_stats(published: list[tuple[tuple[int, int], float]], answers: list[tuple[float, tuple[int, int]]],
                duration_s: float) -> dict:
    """Answer statistics of one phase.

    Args:
        published: [(stamp key, publish time s)] in publish order (malformed ones excluded
            from answers but counted as published for "behind").
        answers: [(arrival time s, stamp key)] of every answer received.
        duration_s: seconds of publishing.
    Returns:
        answers, answers_per_s, latency_ms_{median,p95,max}, behind_{median,max} (newer
        clouds published when the answer arrived), behind_periods_max (in answer periods).
    """
    order = {key: i for i, (key, _) in enumerate(published)}
    times = np.asarray([t for _, t in published])
    latency, behind = [], []
    for arrival, key in answers:
        i = order.get(key)
        if i is None:
            continue
        latency.append((arrival - published[i][1]) * 1e3)
        newest = int(np.searchsorted(times, arrival, side="right")) - 1
        behind.append(max(0, newest - i))
    n = len(latency)
    rate_in = len(published) / duration_s if duration_s > 0 else 0.0
    rate_out = n / duration_s if duration_s > 0 else 0.0
    lat = np.asarray(latency)
    beh = np.asarray(behind)
    return dict(answers=n, answers_per_s=rate_out,
                latency_ms_median=float(np.median(lat)) if n else None,
                latency_ms_p95=float(np.percentile(lat, 95)) if n else None,
                latency_ms_max=float(lat.max()) if n else None,
                behind_median=float(np.median(beh)) if n else None,
                behind_max=int(beh.max()) if n else None,
                behind_periods_max=(float(beh.max()) * rate_out / rate_in) if n and rate_in else None)


def memory_growth_pct(samples: list[tuple[float, float]], duration_s: float) -> float | None:
    """RSS growth in %: the median of the samples in the phase's last quarter against the
    median of those in its second quarter (25-50 %).  Medians, because the allocator moves RSS
    by a few MB from one sample to the next; a leak moves the whole last quarter."""
    def median_of(lo: float, hi: float):
        values = [mb for t, mb in samples if lo * duration_s <= t <= hi * duration_s and np.isfinite(mb)]
        return float(np.median(values)) if values else None

    early, late = median_of(0.25, 0.5), median_of(0.75, 1.0)
    if early is None or late is None:
        return None
    return 100.0 * (late - early) / early


def judge(rows: list[dict]) -> list[dict]:
    """Add each row's goals against the 2 Hz row of the same cloud size (in place; returns rows)."""
    ref = {r["points"]: r for r in rows if r["rate_hz"] == 2.0 and not r["malformed_every"]}
    for row in rows:
        base = ref.get(row["points"])
        if base is None or row is base or not base["latency_ms_median"] or not row["answers"]:
            row["goals"] = None
            continue
        l2 = base["latency_ms_median"]
        row["goals"] = dict(
            reference_rate_per_s=1e3 / l2,
            rate=row["answers_per_s"] >= RATE_GOAL * 1e3 / l2,
            p95_latency=row["latency_ms_p95"] <= LATENCY_GOAL * l2,
            behind=row["behind_periods_max"] <= BEHIND_GOAL,
            memory=row["memory_growth_pct"] is not None and row["memory_growth_pct"] < MEMORY_GOAL_PCT)
    return rows


class StreamBench:
    """The bench's ROS side: a publisher of ``scene_cloud`` / ``object_cloud`` and a recorder
    of ``affordance_cloud`` and ``/diagnostics`` under the node's ``namespace``."""

    def __init__(self, namespace: str):
        from sensor_msgs.msg import PointCloud2

        from o2o_afford_ros.demo.client import AffordanceClient

        self.client = AffordanceClient(namespace, node_name="bench_node_publisher", keep=8)
        self.answers: list[tuple[float, tuple[int, int]]] = []
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.client.node.create_subscription(
            PointCloud2, "affordance_cloud", self._on_answer,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))

    def _on_answer(self, msg) -> None:
        self.answers.append((time.perf_counter(), (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))))

    def stream(self, good, bad, phase: Phase, pid: int, settle_s: float) -> tuple[list, list, list]:
        """Publish ``good`` (and every Nth ``bad``) at the phase's rate -> (published good
        [(key, t)], all published times [(key, t)], rss samples [(t since start, MB)])."""
        client = self.client
        period = 1.0 / phase.rate_hz
        published, everything, rss = [], [], []
        start = time.perf_counter()
        next_pub, next_rss, count = start, start, 0
        while True:
            now = time.perf_counter()
            if now - start >= phase.duration_s:
                break
            if now >= next_pub:
                count += 1
                is_bad = bool(phase.malformed_every) and count % phase.malformed_every == 0
                msg = bad if is_bad else good
                msg.header.stamp = client.node.get_clock().now().to_msg()
                key = (int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
                client.scene_pub.publish(msg)
                t = time.perf_counter()
                everything.append((key, t))
                if not is_bad:
                    published.append((key, t))
                next_pub += period
                if next_pub < now:  # fell behind (a slow publish): keep the rate, skip no beat twice
                    next_pub = now + period
            if now >= next_rss:
                rss.append((now - start, rss_mb(pid)))
                next_rss += 0.5
            client.executor.spin_once(timeout_sec=max(0.0, min(next_pub, next_rss) - time.perf_counter()))
        client.spin_until(lambda: False, settle_s)  # the answers still on their way
        return published, everything, rss


def run(weights: str = "", task: str = "placement", phases: list[Phase] | None = None,
        normals: bool = False, large_points: int = 0, log_dir: Path = Path("demo_out"),
        progress=print) -> dict:
    """Start the node, run ``phases`` (default: :func:`default_phases` at 30 s), stop it -> report."""
    from o2o_afford_ros.demo import scenes as demo_scenes
    from o2o_afford_ros.demo.run import node_environment, start_node, stop_node
    from o2o_afford_ros.pointcloud2 import create_cloud_with_fields
    from o2o_afford_ros.predictor_cache import resolve_weights

    path = resolve_weights(task, weights)
    demo = demo_scenes.load_shipped("placement")
    phases = phases or default_phases(30.0, large_points, 7, len(demo.scene_xyz))
    namespace = f"/o2o_bench_node_{os.getpid()}"
    # this process publishes large clouds too: the same Fast DDS profile as the node's
    for key, value in node_environment().items():
        if key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
            os.environ.setdefault(key, value)
    log_dir.mkdir(parents=True, exist_ok=True)
    log = log_dir / "bench_node.log"
    proc = start_node(namespace, {"task": task, "weights": str(path), "trigger": "topic"}, log)
    bench = StreamBench(namespace)
    client = bench.client
    report: dict = dict(task=task, weights=str(path), cpu=_cpu_name(), cores=os.cpu_count(),
                        normals=normals, node_log=str(log), phases=[])
    try:
        if not client.wait_for_node(120.0):
            raise RuntimeError(f"the node did not start; see {log}")
        if not client.publish_object(demo.object_xyz, "bench", confirm_timeout=30.0):
            raise RuntimeError("the node did not report the object cloud")
        messages: dict[int, tuple] = {}
        for phase in phases:
            if phase.points not in messages:
                xyz = enlarge(demo.scene_xyz, phase.points)
                extra = {} if not normals else {
                    f"normal_{c}": np.resize(demo.scene_normals[:, i], phase.points) for i, c in enumerate("xyz")}
                good = create_cloud_with_fields(client.header("bench"), xyz, extra)
                messages[phase.points] = (good, malformed_copy(good))
                # warm-up: a few answered clouds of this size before the timed phase
                warm = 0
                for _ in range(6):
                    good.header.stamp = client.node.get_clock().now().to_msg()
                    client.scene_pub.publish(good)
                    key = (int(good.header.stamp.sec), int(good.header.stamp.nanosec))
                    warm += client.spin_until(lambda k=key: any(a[1] == k for a in bench.answers[-5:]), 20.0)
                    if warm == 3:
                        break
                if warm < 3:
                    raise RuntimeError(f"the node answered {warm} of 6 warm-up clouds of {phase.points} "
                                       f"points (a cloud larger than the transport allows?); see {log}")
            good, bad = messages[phase.points]
            progress(f"bench-node: {phase.label} ...")
            before = client.diagnostics_values()
            bench.answers.clear()
            published, everything, rss = bench.stream(good, bad, phase, proc.pid, settle_s=2.0)
            client.spin_until(lambda: False, 1.2)  # one more /diagnostics after the phase
            after = client.diagnostics_values()
            row = dict(asdict(phase), published=len(everything), published_good=len(published))
            stats = phase_stats(everything, bench.answers, phase.duration_s)
            row.update(stats)
            row["memory_growth_pct"] = memory_growth_pct(rss, phase.duration_s)
            row["rss_mb_start"], row["rss_mb_end"] = (rss[0][1], rss[-1][1]) if rss else (None, None)
            row["rss_mb_samples"] = [round(mb, 1) for _, mb in rss]
            for name in ("scene_received", "dropped", "rejected", "processed"):
                row[f"node_{name}"] = int(after.get(name, 0)) - int(before.get(name, 0))
            for name in ("inference_ms_median", "latency_ms_median"):
                row[f"node_{name}"] = float(after.get(name, "nan"))
            report["phases"].append(row)
            if proc.poll() is not None:
                raise RuntimeError(f"the node exited with {proc.returncode} during {phase.label}; see {log}")
    finally:
        client.close()
        report["node_exit_code"] = stop_node(proc)
    judge(report["phases"])
    return report


def _cpu_name() -> str:
    """The CPU's model name (o2o_core.platform.cpu_features)."""
    from o2o_core.platform.cpu_features import cpu_features

    return cpu_features().model or "unknown CPU"


def _fmt(value, spec: str = ".0f") -> str:
    return "-" if value is None else format(value, spec)


def table(report: dict) -> str:
    """The report as a markdown table (one row per phase) with the goals' verdicts."""
    lines = ["| input | answers/s | latency median / p95 / max (ms) | behind median / max (clouds; max in "
             "answer periods) | node memory growth | node: received / dropped / rejected | goals |",
             "|---|---|---|---|---|---|---|"]
    for r in report["phases"]:
        goals = r.get("goals")
        verdict = "reference" if goals is None else ", ".join(
            f"{name} {'met' if ok else 'MISSED'}" for name, ok in goals.items() if name != "reference_rate_per_s")
        if goals:
            verdict += f" (reference {goals['reference_rate_per_s']:.1f}/s)"
        bad = f", every {r['malformed_every']}th malformed" if r["malformed_every"] else ""
        lines.append(
            f"| {r['points']} pts, {r['rate_hz']:g} Hz{bad} ({r['duration_s']:g} s) | {r['answers_per_s']:.2f} | {_fmt(r['latency_ms_median'])} / "
            f"{_fmt(r['latency_ms_p95'])} / {_fmt(r['latency_ms_max'])} | {_fmt(r['behind_median'], '.0f')} / "
            f"{_fmt(r['behind_max'], 'd')} ({_fmt(r['behind_periods_max'], '.2f')}) | "
            f"{_fmt(r['memory_growth_pct'], '+.1f')} % | {r['node_scene_received']} / {r['node_dropped']} / "
            f"{r['node_rejected']} | {verdict} |")
    return "\n".join(lines)
