"""The paper's experiments as commands (``coil reproduce``), one module per concern, each
reading only from those before it: ``spec`` (the studies and their schedule), ``collect``
(copying runs in, reading them back), ``recommend`` (BO refits, ``recommendation.json``),
``demonstrator_check``, ``claims`` (statistics and verdicts), ``figures``, ``report`` and
``coadaptation_report`` (the tables), ``pipeline`` (the command: train, collect, evaluate,
report)."""
