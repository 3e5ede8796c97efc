"""gaitlib — multibody dynamics of human gait on Pinocchio and CasADi.

Conventions (stated once; every module refers here)
----------------------------------------------------
Lab frame
    X forward (walking direction), Y left, Z up, right-handed, as in the thesis.
    C3D files are rotated into this frame at the I/O boundary (:mod:`gaitlib.io`).
Units
    SI everywhere inside the library: metres, seconds, kilograms, newtons, newton-metres,
    radians. Conversions (mm, N·mm, degrees) happen only at the I/O boundary (:mod:`gaitlib.io`,
    :mod:`gaitlib.io.forceplates`). Names carry the
    unit where it is not obvious (``*_m``, ``*_N``, ``*_Nm``, ``*_s``, ``*_hz``, ``*_kg``).
Arrays
    Time series are ``(n_frames, ...)``; 3-vectors are the last axis.
Ground reaction
    Always the wrench exerted *by the ground on the subject*, expressed in the lab frame.
Sides
    Suffix/prefix ``L``/``R`` (``"left"``/``"right"`` in APIs), as the C3D labels.
Angles
    Absolute segment orientation ``S = Sγ·Sβ·Sα`` (thesis Eq. 3.18–3.19): rotations about the
    lab axes X (α), Y (β) and Z (γ), applied in that order.

References
----------
The thesis the book follows is in ``shared/thesis``; equation numbers in docstrings
(“Eq. (4.8)”) refer to it.
"""

__version__ = "0.1.0"
