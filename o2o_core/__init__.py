"""o2o_core: the ROS-free library of o2o-afford-ros.

Point operations, the O2O-Afford network and its baselines, task specifications,
checkpoints, the dataset reader, training, evaluation and inference.  Importing this
package is cheap: heavy dependencies (torch, scipy, open3d) are imported by the
submodules that use them.

At the root sit only the names every part shares (``tasks``, ``categories``, ``methods``,
``config_flags``) and the ``o2o`` command (``cli``); the rest lives in subpackages, layered
as docs/architecture.md shows ("The tree", "Layers inside o2o_core").
"""

__version__ = "0.1.0"
