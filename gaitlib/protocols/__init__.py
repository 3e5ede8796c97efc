"""Marker protocols as data: marker sets, aliases, joint-centre and axis rules, the
correspondence of a protocol's targets with the model's frames.

Modules: :mod:`~gaitlib.protocols.markersets` (the rule language and the marker-set tables of
``gaitlib/tables/markersets``), :mod:`~gaitlib.protocols.protocol` (a protocol = marker set +
model topology; detection from a file's labels), :mod:`~gaitlib.protocols.joint_centres`
(rules evaluated on marker trajectories), :mod:`~gaitlib.protocols.targets` (the joint-centre
and axis targets over time that the consistency solve matches).

May import: :mod:`gaitlib.core`.
Must not import: :mod:`gaitlib.io` or anything above it (a protocol names no file reader; it
takes anything with ``labels``).
"""
