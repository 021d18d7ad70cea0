"""What the code runs on and where it came from, each asked in one place:

- :mod:`~o2o_core.platform.cpu_features`: the CPU's instruction sets and native bf16
  (detected once), and the fp32 fallback for a bf16 request on a CPU without it;
- :mod:`~o2o_core.platform.devices`: a ``--device`` / ``device`` value -> a torch device;
- :mod:`~o2o_core.platform.provenance`: the git commit of the checkout, and paths written
  so that they hold on another machine.

Imports nothing else of ``o2o_core``; torch only inside :mod:`~o2o_core.platform.devices`.
(The stdlib's ``platform`` is unaffected: every import here is absolute.)
"""
