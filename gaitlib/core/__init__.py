"""The floor every other layer stands on: error classes, batched rotations, text tables,
the core count for threads.

Modules: :mod:`~gaitlib.core.errors` (every exception and warning gaitlib raises),
:mod:`~gaitlib.core.rotations` (rotation matrices, quaternions, the thesis's absolute angles
S = Sγ·Sβ·Sα, batched over frames), :mod:`~gaitlib.core.formatting` (rounded JSON values and
plain-text tables), :mod:`~gaitlib.core.parallel` (how many worker threads to use).

May import: numpy, scipy and the standard library.
Must not import: any other gaitlib package.
"""
