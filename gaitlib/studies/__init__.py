"""Studies built on the chain: the uncertainty study of thesis Chapter 4, the comparison
with Plug-in-Gait, per-stride curves, the IDA timing, and synthetic trials of known answer.

Modules: :mod:`~gaitlib.studies.uncertainty`, :mod:`~gaitlib.studies.pig`,
:mod:`~gaitlib.studies.strides`, :mod:`~gaitlib.studies.ida_speed`,
:mod:`~gaitlib.studies.synthetic`.

May import: every layer up to :mod:`gaitlib.contact`.
Must not import: :mod:`gaitlib.apps`, :mod:`gaitlib.book`.
"""
