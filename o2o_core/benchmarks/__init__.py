"""Benchmarks of o2o_core (not tests): one module per benchmark, each runnable on its own.

Each benchmark runs as an ``o2o`` subcommand (``inference``, ``grouped_training``, ``grouped_scoring``) or as
``python -m o2o_core.benchmarks.<name>`` (the others), and times the variants it compares
in the same process, so their ratios are what to compare across machines (docs/PERFORMANCE.md records each command with its CPU).  All but
``training_throughput`` (one line per preset, JSON with ``--out``) print one JSON object
as the last stdout line.

Benchmarks:

- ``inference``: ``o2o bench``, ``Predictor.predict``'s fast path against the
  straightforward reference and the FLOP floor of the object-kernel convolution.
- ``inference_micro``: two fast-path pieces on one thread against their plain forms (the
  native 3-NN scalar vs vector search, the encoders' plain vs inference form).
- ``network``: the network's training step (forward + BCE + backward + Adam) against its
  FLOP floor, and the point ops (FPS, 3-NN by k-d tree vs brute force, ball query).
- ``grouped_training``: ``o2o bench-train``, a training step on grouped batches (G scans
  x Q queries) against one query per sample, on the same synthetic samples;
  ``python -m o2o_core.benchmarks.grouped_training --profile --method M`` profiles one
  grouped step instead (phases, encoders and point ops, top ATen ops).
- ``grouped_scoring``: ``o2o bench-eval``, scoring trials (``o2o eval``, validation) with
  each scan's trials in one forward against one trial per sample, on the same trials.
- ``training_throughput``: samples/s of ``o2o train``'s own loop on a synthetic dataset
  with the paper's cloud sizes.

Their shared inputs: ``scene`` (a synthetic table-top scan and a mug, numpy + trimesh),
``random_model`` (a seeded random network with non-trivial BatchNorm statistics),
``flop_floor`` (FLOP counts and GEMM throughput measured in the same run).  Tests use
``scene``, ``random_model`` and ``inference.TINY`` (a tiny preset) as fixtures.

Layering: a benchmark may import any other part of ``o2o_core``; nothing in ``o2o_core``
imports ``o2o_core.benchmarks`` except the ``o2o`` subcommands that run them
(``o2o_core/commands``).
"""
