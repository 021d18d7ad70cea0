"""``o2o demo``: the node's end-to-end demo and the client it talks to the node with.

- :mod:`.run`: the demo itself (starts the node as its own process, publishes scenes,
  writes pictures and ``summary.json``);
- :mod:`.scenes`: its inputs, the shipped scans under ``data/`` or a scene generated with
  sim_datagen (imported inside :func:`.scenes.generate` only, in the publishing process);
- :mod:`.client`: :class:`.client.AffordanceClient`, an rclpy peer of a running node
  (topics, the ``predict`` service, parameters, lifecycle), used by the demo, the tools and
  the tests.

Nothing here is imported by the running node.
"""
