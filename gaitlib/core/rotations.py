"""Rotations of many frames at once: matrices, quaternions, rotation vectors, and the
thesis's absolute segment angles S = Sγ·Sβ·Sα (Eq. 3.18–3.19).

Quaternions are stored (x, y, z, w), as Pinocchio and scipy store them. Each conversion was
timed against :class:`scipy.spatial.transform.Rotation` by ``benchmarks/rotations.py`` (9648
rotations = the real trial's 1206 frames × 8 bodies, one thread, median of 7 × 50 calls;
``results/benchmarks_rotations.json``); all stay hand-written:

=============================  =========  ========  ==============================================
conversion                     gaitlib    scipy     why hand-written
=============================  =========  ========  ==============================================
matrix → quaternion            1.3 ms     5.1 ms    3.9× faster (Eigen's pivoting, as Pinocchio)
log₃ (matrix → rotation vec.)  0.40 ms    7.4 ms    19× faster
quaternion product             1.3 ms     6.6 ms    5.1× faster
quaternion → matrix            0.26 ms    0.15 ms   bit-identical to Pinocchio's (Eigen's) formula
exp₃ (rotation vec. → quat.)   0.30–0.58  0.22–0.28 bit-identical to the earlier results
=============================  =========  ========  ==============================================

For the last two scipy is faster, but its results differ in the last bits (1.1e-15 for the
matrices; 1.4e-20 for exp₃ at the consistency solve's 1e-4 rad steps, where scipy switches to
its Taylor series below 1e-3 rad). With scipy in both, ``gaitlib ida`` on the treadmill trial
wrote joint moments that differ in the 8th–9th significant digit on dozens of rows, against
less than 1 ms of the 0.7 s chain saved; the chain's outputs stay bit-identical instead.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "skew_batch",
    "log3_batch",
    "jlog3_batch",
    "exp3_quaternion",
    "quaternion_product",
    "rotation_to_quaternion",
    "quaternion_matrices",
    "skew",
    "axis_rotations",
    "rotation_from_angles",
    "angles_from_rotation",
    "angular_velocity_map",
]



def skew_batch(w: np.ndarray) -> np.ndarray:
    """[w]ₓ of each row of ``w`` (m, 3) → (m, 3, 3)."""
    z = np.zeros(len(w))
    return np.stack([np.stack([z, -w[:, 2], w[:, 1]], -1),
                     np.stack([w[:, 2], z, -w[:, 0]], -1),
                     np.stack([-w[:, 1], w[:, 0], z], -1)], -2)


def log3_batch(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vectors ω = log₃(R) (m, 3) and angles θ = |ω| (m,) of rotations (m, 3, 3)
    below π (θ/(2 sin θ) · vee(R − Rᵀ); Taylor series near 0)."""
    cos = np.clip(0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    small = theta < 1e-4
    sin = np.sin(theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    return f[:, None] * vee, theta


def jlog3_batch(w: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Jacobian of log₃ (as ``pinocchio.Jlog3``): I + ½[ω]ₓ + c(θ)[ω]ₓ², c = 1/θ² − (1 + cos θ)/(2θ sin θ)."""
    W = skew_batch(w)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    c = np.where(small, 1.0 / 12.0 + theta**2 / 720.0, 1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)))
    return np.eye(3) + 0.5 * W + c[:, None, None] * (W @ W)


def exp3_quaternion(w: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of exp₃(ω) for rows of ``w`` (m, 3) (kept hand-written:
    scipy's ``Rotation.from_rotvec`` is as fast but switches to its Taylor series below 1e-3
    rad, where the consistency solve's small steps are, and so changes the chain's results in the
    9th digit; see the module docstring)."""
    theta = np.linalg.norm(w, axis=1)
    small = theta < 1e-6
    s = np.where(small, 0.5 - theta**2 / 48.0, np.sin(0.5 * theta) / np.where(small, 1.0, theta))
    return np.column_stack([s[:, None] * w, np.cos(0.5 * theta)])


def quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a ⊗ b of quaternions stored (x, y, z, w), (m, 4), normalised."""
    av, aw, bv, bw = a[:, :3], a[:, 3:], b[:, :3], b[:, 3:]
    out = np.column_stack([aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, axis=1, keepdims=True)])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotations (m, 3, 3), for all at once by the same
    arithmetic as Eigen's (and so ``pinocchio.Quaternion(R)``'s) conversion: from the trace
    when it is positive, else pivoting on the largest diagonal entry."""
    R = np.asarray(R, dtype=float)
    m = len(R)
    out = np.empty((m, 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    pos = tr > 0.0
    if pos.any():
        Rp = R[pos]
        t = np.sqrt(tr[pos] + 1.0)
        out[pos, 3] = 0.5 * t
        t = 0.5 / t
        out[pos, 0] = (Rp[:, 2, 1] - Rp[:, 1, 2]) * t
        out[pos, 1] = (Rp[:, 0, 2] - Rp[:, 2, 0]) * t
        out[pos, 2] = (Rp[:, 1, 0] - Rp[:, 0, 1]) * t
    piv = np.zeros(m, dtype=int)
    piv[R[:, 1, 1] > R[:, 0, 0]] = 1
    piv[R[:, 2, 2] > R[np.arange(m), piv, piv]] = 2
    for i in range(3):
        rows = ~pos & (piv == i)
        if not rows.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        Rr = R[rows]
        t = np.sqrt(Rr[:, i, i] - Rr[:, j, j] - Rr[:, k, k] + 1.0)
        out[rows, i] = 0.5 * t
        t = 0.5 / t
        out[rows, 3] = (Rr[:, k, j] - Rr[:, j, k]) * t
        out[rows, j] = (Rr[:, j, i] + Rr[:, i, j]) * t
        out[rows, k] = (Rr[:, k, i] + Rr[:, i, k]) * t
    return out


def quaternion_matrices(xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) stored (x, y, z, w), by the
    arithmetic of Eigen's ``toRotationMatrix`` that Pinocchio's joints use, so that the batched
    forward kinematics reproduces ``pinocchio.forwardKinematics`` bit for bit (scipy is faster
    here but not identical: see the module docstring)."""
    xyzw = np.asarray(xyzw, dtype=float)
    x, y, z, w = np.moveaxis(xyzw, -1, 0)
    out = np.empty((*xyzw.shape[:-1], 3, 3))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, xw, yw, zw = x * y, x * z, y * z, x * w, y * w, z * w
    out[..., 0, 0] = 1 - 2 * (yy + zz)
    out[..., 0, 1] = 2 * (xy - zw)
    out[..., 0, 2] = 2 * (xz + yw)
    out[..., 1, 0] = 2 * (xy + zw)
    out[..., 1, 1] = 1 - 2 * (xx + zz)
    out[..., 1, 2] = 2 * (yz - xw)
    out[..., 2, 0] = 2 * (xz - yw)
    out[..., 2, 1] = 2 * (yz + xw)
    out[..., 2, 2] = 1 - 2 * (xx + yy)
    return out


def skew(t: np.ndarray) -> np.ndarray:
    """The cross-product matrix ``[t]ₓ`` (3, 3): ``[t]ₓ x = t × x``."""
    return np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])


def axis_rotations(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) about coordinate axis ``axis`` by ``angle`` (n,) rad."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((len(angle), 3, 3))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    R[:, axis, axis] = 1.0
    R[:, i, i] = c
    R[:, k, k] = c
    R[:, k, i] = s
    R[:, i, k] = -s
    return R


def rotation_from_angles(alpha: float | np.ndarray, beta: float | np.ndarray, gamma: float | np.ndarray) -> np.ndarray:
    """Rotation matrix ``S = Sγ·Sβ·Sα`` of thesis Eqs. (3.18)–(3.19).

    Successive rotations about the fixed lab axes X (α), then Y (β), then Z (γ).
    ``b = S a`` maps a vector of the segment (reference posture) to the lab (Eq. 3.20).

    Parameters
    ----------
    alpha, beta, gamma : float or ndarray, broadcastable shapes (...)
        Angles [rad].

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Examples
    --------
    >>> np.round(rotation_from_angles(0.0, np.pi / 2, 0.0) @ [0, 0, -1], 12) + 0.0
    array([-1.,  0.,  0.])
    """
    a, b, g = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (alpha, beta, gamma)))
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    R = np.empty(a.shape + (3, 3))
    R[..., 0, 0] = cg * cb
    R[..., 0, 1] = cg * sb * sa - sg * ca
    R[..., 0, 2] = cg * sb * ca + sg * sa
    R[..., 1, 0] = sg * cb
    R[..., 1, 1] = sg * sb * sa + cg * ca
    R[..., 1, 2] = sg * sb * ca - cg * sa
    R[..., 2, 0] = -sb
    R[..., 2, 1] = cb * sa
    R[..., 2, 2] = cb * ca
    return R


def angles_from_rotation(R: np.ndarray) -> np.ndarray:
    """Absolute angles (α, β, γ) with ``R = Sγ·Sβ·Sα`` (inverse of :func:`rotation_from_angles`).

    The thesis solves Eqs. (3.22)–(3.23) by Newton–Raphson; this closed form gives the same
    branch, β ∈ [−π/2, π/2], α, γ ∈ (−π, π].  At the singularity |β| = π/2 (Eq. 3.93's T is
    singular there) α is set to 0 and γ absorbs the remaining rotation.

    Parameters
    ----------
    R : ndarray, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    ndarray, shape (..., 3)
        [α, β, γ] in rad.
    """
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"R must have shape (..., 3, 3), got {R.shape}")
    beta = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    cb = np.hypot(R[..., 0, 0], R[..., 1, 0])
    regular = cb > 1e-9
    alpha = np.where(regular, np.arctan2(R[..., 2, 1], R[..., 2, 2]), 0.0)
    gamma = np.where(regular, np.arctan2(R[..., 1, 0], R[..., 0, 0]), np.arctan2(-R[..., 0, 1], R[..., 1, 1]))
    return np.stack([alpha, beta, gamma], axis=-1)


def angular_velocity_map(alpha: float | np.ndarray, beta: float | np.ndarray, gamma: float | np.ndarray) -> np.ndarray:
    """Matrix T of thesis Eq. (3.93): ω = T(β, γ)·[α̇, β̇, γ̇]ᵀ.

    ω is the angular velocity of the segment expressed in the **lab** frame (Pinocchio's
    ``LOCAL_WORLD_ALIGNED`` angular part): ``ω = γ̇ e_Z + β̇ Sγ e_Y + α̇ Sγ Sβ e_X``, which is
    the right-hand side of Eq. (3.92) and (B.1).  (Eq. 3.92 labels it via ``Sᵀ Ṡ``, which would
    be the body-frame velocity; the printed components are those of ``Ṡ Sᵀ``.)

    Parameters
    ----------
    alpha, beta, gamma : float or ndarray, broadcastable shapes (...)
        Angles [rad] (α does not enter T).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    a, b, g = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (alpha, beta, gamma)))
    cb, sb, cg, sg = np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    T = np.zeros(a.shape + (3, 3))
    T[..., 0, 0] = cb * cg
    T[..., 0, 1] = -sg
    T[..., 1, 0] = cb * sg
    T[..., 1, 1] = cg
    T[..., 2, 0] = -sb
    T[..., 2, 2] = 1.0
    return T
