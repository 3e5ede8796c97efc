"""Forward dynamics driven by the IDA torques (thesis Chapter 5): integrators on the
configuration manifold, PD control, natural-coordinates forward dynamics, and the tracking
runs over a trial's windows.

Modules: :mod:`~gaitlib.simulation.fdyn` (problems, integrators, controllers),
:mod:`~gaitlib.simulation.tracking` (open-loop and PD runs on the trial).

May import: every layer up to :mod:`gaitlib.kinetics`.
Must not import: :mod:`gaitlib.contact` or anything above it.
"""
