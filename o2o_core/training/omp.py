"""OpenMP wait policy for the training commands: sleep at barriers instead of spinning.

torch's CPU kernels run on an OpenMP thread team.  By default (libgomp) a thread that
finishes its share spins at the barrier for a while; on a machine whose cores are shared
with other jobs the spinning threads take the cores from the ones doing the work.  On the
2-core development machine under load (load average ~7), a two-thread `o2o bench-train
--method b-bbox` step took 7.4 s spinning and 0.41 s with ``OMP_WAIT_POLICY=PASSIVE``
(docs/PERFORMANCE.md).  The policy is read when the OpenMP runtime loads, i.e. when torch
is first imported, so it has to be set before that.
"""

from __future__ import annotations

import os
import sys


def prefer_passive_wait() -> str:
    """Set ``OMP_WAIT_POLICY=PASSIVE`` unless the user set a policy; returns the policy in force.

    Returns ``"PASSIVE"`` / the user's value, or ``"unchanged (torch already loaded)"`` when
    torch was imported before this call (the runtime has read its settings already).
    """
    if "OMP_WAIT_POLICY" in os.environ:
        return os.environ["OMP_WAIT_POLICY"]
    if "torch" in sys.modules:
        return "unchanged (torch already loaded)"
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    return "PASSIVE"
