"""Dataset format (HDF5 shards + manifest) and the reader that yields training samples.

    from o2o_core.data import TrialDataset, ShardWriter

Modules: schema (shard layout), writer, reader, manifest, splits (which split trains and
which evaluate, and where ``--data DIR`` keeps each), samples (trials -> network inputs,
subsampled, for evaluation and training).
"""

from .manifest import read_manifest, summarize_split, write_manifest
from .reader import TrialDataset, resolve_shards
from .schema import FORMAT_VERSION, shard_name, split_dir
from .writer import ShardWriter

__all__ = ["TrialDataset", "ShardWriter", "resolve_shards", "read_manifest", "write_manifest",
           "summarize_split", "FORMAT_VERSION", "shard_name", "split_dir"]
