"""What users run: the ``gaitlib`` command (``ida``, ``batch``, ``stream``, ``export``), many
trials on a pool or a Dask cluster, streaming IDA, and the export to OpenSim and biorbd.

Modules: :mod:`~gaitlib.apps.cli` (the entry point), :mod:`~gaitlib.apps.ida_command`
(``gaitlib ida``), :mod:`~gaitlib.apps.batch`, :mod:`~gaitlib.apps.streaming`,
:mod:`~gaitlib.apps.export`.

May import: every layer up to :mod:`gaitlib.studies`.
Must not import: :mod:`gaitlib.book`.
"""
