"""Dataset format (HDF5 shards + manifest) and the reader that yields training samples."""
