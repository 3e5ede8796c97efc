"""The body: segment parameters, Pinocchio models, the subject's model from measured joint
centres, natural coordinates.

Modules: :mod:`~gaitlib.body.anthropometry` (BSP tables and regressions, thesis and trial
geometry), :mod:`~gaitlib.body.model` (specs and builders of the 3D and sagittal models),
:mod:`~gaitlib.body.subject` (the subject's model for a protocol, fitted to a trial's
targets), :mod:`~gaitlib.body.natural` (the natural-coordinates formulation, CasADi),
:mod:`~gaitlib.body.batch_kinematics` (joint placements of a model over many frames at once).

May import: :mod:`gaitlib.core`, :mod:`gaitlib.protocols`, :mod:`gaitlib.io`.
Must not import: :mod:`gaitlib.motion` or anything above it.
"""
