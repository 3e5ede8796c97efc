"""From markers to a rigid-body motion: marker filters, joint targets, the kinematic
consistency solve, independent coordinates and splines, gait events, joint angles.

Modules: :mod:`~gaitlib.motion.signal` (SSA, Butterworth, splines, Bézier),
:mod:`~gaitlib.motion.markers` (marker filter → joint-centre and axis targets),
:mod:`~gaitlib.motion.consistency` (the weighted consistency solve, thesis Section 4.3.1),
:mod:`~gaitlib.motion.coordinates` (independent coordinates z, smoothing, back to (q, v, a),
:class:`~gaitlib.motion.coordinates.Motion`), :mod:`~gaitlib.motion.events` (gait events,
strides, support phases), :mod:`~gaitlib.motion.angles` (joint angles).

May import: :mod:`gaitlib.core`, :mod:`gaitlib.protocols`, :mod:`gaitlib.io`, :mod:`gaitlib.body`.
Must not import: :mod:`gaitlib.kinetics` or anything above it.
"""
