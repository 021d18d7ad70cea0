"""o2o_afford_ros: the ROS 2 perception node serving O2O affordances to planners.

rclpy is imported only by the node modules, so the PointCloud2 codec's pure-numpy parts
and ``o2o --help`` work without a ROS environment.
"""

__version__ = "0.1.0"
