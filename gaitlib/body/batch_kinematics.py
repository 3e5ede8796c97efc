"""Forward kinematics and configuration updates of a Pinocchio model for many frames at once.

For models of a free-flyer root followed by spherical joints (the trial and measured models of
every shipped protocol), :func:`joint_tree` reads the tree once and
:func:`joint_placements_batch` / :func:`integrate_batch` then do what
``pinocchio.forwardKinematics`` and ``pinocchio.integrate`` do, for all frames of a trial in a
few array operations. Used by the consistency solve (:mod:`gaitlib.motion.consistency`), the
independent coordinates (:mod:`gaitlib.motion.coordinates`) and the frame positions of the
IDA (:mod:`gaitlib.kinetics.inverse_dynamics`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from gaitlib.core.rotations import exp3_quaternion, quaternion_matrices, quaternion_product, skew_batch

__all__ = [
    "JointTree",
    "joint_tree",
    "integrate_batch",
    "joint_placements_batch",
]


@dataclass(frozen=True)
class JointTree:
    """What the batched kinematics needs of a free-flyer + spherical-joint model."""

    parents: tuple[int, ...]        # parent joint of joint j (index j − 1), 0 = universe
    placement_R: np.ndarray         # (nj, 3, 3) joint placements in the parent joint frame
    placement_t: np.ndarray         # (nj, 3)
    idx_q: tuple[int, ...]
    idx_v: tuple[int, ...]
    support: tuple[tuple[int, ...], ...]  # joints from the root to joint j, inclusive


def joint_tree(model: pin.Model) -> JointTree | None:
    """The model's tree if it is a free-flyer root with identity placement followed by
    spherical joints only (the trial and measured models), else None."""
    nj = model.njoints - 1
    if nj < 1 or model.joints[1].shortname() != "JointModelFreeFlyer" or not model.jointPlacements[1].isIdentity():
        return None
    if any(model.joints[j].shortname() != "JointModelSpherical" for j in range(2, model.njoints)):
        return None
    parents = tuple(int(model.parents[j]) for j in range(1, model.njoints))
    support = []
    for j in range(1, model.njoints):
        chain, k = [], j
        while k > 0:
            chain.append(k)
            k = int(model.parents[k])
        support.append(tuple(reversed(chain)))
    return JointTree(parents=parents,
                     placement_R=np.array([model.jointPlacements[j].rotation for j in range(1, model.njoints)]),
                     placement_t=np.array([model.jointPlacements[j].translation for j in range(1, model.njoints)]),
                     idx_q=tuple(model.joints[j].idx_q for j in range(1, model.njoints)),
                     idx_v=tuple(model.joints[j].idx_v for j in range(1, model.njoints)),
                     support=tuple(support))


def integrate_batch(tree: JointTree, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """``pinocchio.integrate`` for every row: the free-flyer moves by exp₆ of its local
    twist (p ← p + R·V(ω)·v, R ← R·exp₃(ω)), each spherical joint by R ← R·exp₃(ω)."""
    q = q.copy()
    v, w = dq[:, 0:3], dq[:, 3:6]
    theta = np.linalg.norm(w, axis=1)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    c1 = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    c2 = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (t - np.sin(t)) / t**3)
    W = skew_batch(w)
    Vv = v + c1[:, None] * np.einsum("nij,nj->ni", W, v) + c2[:, None] * np.einsum("nij,nj->ni", W @ W, v)
    R0 = quaternion_matrices(q[:, 3:7])
    q[:, :3] += np.einsum("nij,nj->ni", R0, Vv)
    q[:, 3:7] = quaternion_product(q[:, 3:7], exp3_quaternion(w))
    for iq, iv in zip(tree.idx_q[1:], tree.idx_v[1:]):
        q[:, iq:iq + 4] = quaternion_product(q[:, iq:iq + 4], exp3_quaternion(dq[:, iv:iv + 3]))
    return q


def joint_placements_batch(tree: JointTree, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (n, nj, 3, 3) and origins (n, nj, 3) of every joint (index j − 1)
    for configurations q (n, nq): the forward kinematics of ``pinocchio.forwardKinematics``
    (``oMi``) for all frames at once."""
    n, nj = len(q), len(tree.parents)
    R = np.empty((n, nj, 3, 3))
    p = np.empty((n, nj, 3))
    R[:, 0] = quaternion_matrices(q[:, 3:7])
    p[:, 0] = q[:, :3]
    for c in range(1, nj):
        par = tree.parents[c] - 1
        iq = tree.idx_q[c]
        Rp = R[:, par] @ tree.placement_R[c]
        R[:, c] = Rp @ quaternion_matrices(q[:, iq:iq + 4])
        p[:, c] = p[:, par] + R[:, par] @ tree.placement_t[c]
    return R, p
