"""The names of the trainable methods: the network and the paper's baselines and ablation.

The one list every package reads (``o2o train --method``, ``o2o bench-train``, the
evaluation records, the model registry); torch-free, so command lines can be built
without loading the network.  What each method is: docs/network.md and
``o2o_core.models.affordance``.
"""

from __future__ import annotations

#: ours (the paper's network), the three baselines (B-PosNor, B-Bbox, B-3Branch) and the
#: ablation without the object-kernel point convolution, in the order of the results tables.
METHODS: tuple[str, ...] = ("ours", "b-posnor", "b-bbox", "b-3branch", "ablated")
