"""``o2o replay BAG``: play a rosbag2 recording into ROS 2 with /clock, or predict it offline.

ROS mode: o2o_afford_ros/tools/replay.py (clouds, /tf, /tf_static and /clock at the recorded pace).
``--offline``: o2o_afford_ros/tools/replay_offline.py (the node's pipeline over the scene clouds,
no ROS; results written beside the bag or to ``--out``).  Bad input -> one line, exit 2.
"""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``replay`` sub-parser."""
    parser = subparsers.add_parser(
        "replay", help="play a rosbag2 folder / .mcap file into ROS 2 with /clock (for a node on "
                       "use_sim_time), or --offline: the node's predictions over its scene clouds",
        description="Publish a bag's PointCloud2 topics, /tf and /tf_static (latched) and /clock "
                    "at the recorded pace, as recorded (raw CDR bytes); run the node with "
                    "use_sim_time:=true. With --offline, run the node's own pipeline over the "
                    "bag's scene clouds without ROS and write the results (docs/node.md, "
                    "'Bag replay').")
    parser.add_argument("bag", help="rosbag2 folder (sqlite3 or mcap storage) or a .mcap file")
    parser.add_argument("--object-topic", default="auto",
                        help="bag topic of the acting object's cloud (auto: the PointCloud2 topic "
                             "named .../object_cloud; '' for none); latched on replay")
    timing = parser.add_argument_group("window and pace")
    timing.add_argument("--start", type=float, default=0.0,
                        help="seconds after the bag's first message to start at (default 0)")
    timing.add_argument("--duration", type=float, default=None, help="seconds of bag to play (default: to the end)")
    timing.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1: recorded pace)")
    timing.add_argument("--loop", action="store_true", help="play the window again and again (Ctrl-C stops)")
    timing.add_argument("--clock-hz", type=float, default=100.0,
                        help="/clock ticks per wall second between messages (default 100; 0: only at messages)")
    ros = parser.add_argument_group("ROS mode")
    ros.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                     help="publish bag topic FROM as TO (repeatable), e.g. /camera/points:=/ns/scene_cloud")
    ros.add_argument("--wait-subscribers", type=float, default=0.0, metavar="SECONDS",
                     help="first wait up to this long for every cloud topic to have a subscriber")
    off = parser.add_argument_group("offline mode")
    off.add_argument("--offline", action="store_true", help="predict without ROS instead of publishing")
    off.add_argument("--task", default=None, help="the node's task parameter (offline; default placement)")
    off.add_argument("--weights", default="", help="checkpoint (offline; default: the task's shipped weights)")
    off.add_argument("--out", default="", help="results folder (offline; default: <bag>.affordance-<task> beside the bag)")
    off.add_argument("--scene-topic", default="auto",
                     help="bag topic of the scene cloud (offline; auto: .../scene_cloud, or the only other cloud)")
    off.add_argument("--param", action="append", default=[], metavar="NAME:=VALUE",
                     help="a node parameter for the offline run (repeatable), e.g. top_k:=3")
    off.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=_run)


def _run(args) -> int:
    import json

    if args.offline:
        return _offline(args)
    if args.task or args.weights or args.out or args.param:
        raise ValueError("--task, --weights, --out and --param are for --offline")
    from o2o_afford_ros.tools.replay import parse_remaps, replay

    stats = replay(args.bag, object_topic=args.object_topic, remaps=parse_remaps(args.remap),
                   rate=args.rate, start_s=args.start, duration_s=args.duration,
                   loops=None if args.loop else 1, clock_hz=args.clock_hz,
                   wait_subscribers_s=args.wait_subscribers)
    print(json.dumps(stats.summary(), sort_keys=True))
    return 0


def _offline(args) -> int:
    from o2o_afford_ros.tools import replay_offline

    if args.remap or args.loop or args.rate != 1.0 or args.wait_subscribers:
        raise ValueError("--remap, --loop, --rate and --wait-subscribers are for the ROS mode, not --offline")
    overrides = dict(replay_offline.parse_param(p) for p in args.param)
    index = replay_offline.run(args.bag, args.out or None, task=args.task or "placement",
                               weights=args.weights, overrides=overrides, scene_topic=args.scene_topic,
                               object_topic=args.object_topic, start_s=args.start,
                               duration_s=args.duration, progress=not args.no_progress)
    clouds = index["clouds"]
    ok = sum(c["status"] == "ok" for c in clouds)
    out = args.out or str(replay_offline.default_out(args.bag, index["task"]))
    print(f"replay --offline: {ok} of {len(clouds)} scene clouds of {index['scene_topic']} "
          f"predicted ({index['task']}, model {index['model_id']}) -> {out}/results.json")
    for c in clouds:
        if c["status"] != "ok":
            print(f"  cloud {c['index']} ({c['stamp']['sec']}.{c['stamp']['nanosec']:09d}): "
                  f"[{c['status']}] {c['message']}")
    return 0
