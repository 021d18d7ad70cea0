"""Tools around the node, each behind an ``o2o`` subcommand (o2o_afford_ros/commands/):

- :mod:`.bench_node`: ``o2o bench-node``, the node as its own process under a camera stream;
- :mod:`.bag`, :mod:`.replay`, :mod:`.replay_offline`: ``o2o replay``, a rosbag2 recording
  read without ROS and played to a running node, or run through the node's pipeline offline;
- :mod:`.suggestion_eval`, :mod:`.suggestion_summary`: ``o2o eval-suggestions``, the node's
  pose suggestions simulated in sim_datagen's task environments (the only tool that imports
  sim_datagen) and their summary JSON.

Nothing here is imported by the running node.
"""
