"""Run directories: the one reader of a run (:class:`~coil.runs.rundir.RunDir`), checksummed
manifests, checkpoints, the CSV and TensorBoard tables, and the one-writer lock."""
