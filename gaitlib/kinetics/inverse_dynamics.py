"""Inverse dynamics of the trial: the total external wrench and the joint torques (Chapter 4).

* :func:`inverse_dynamics` — Pinocchio RNEA with the free-flyer root. Its six root entries are
  the wrench the environment must apply to the pelvis to produce the motion: the thesis's
  total contact wrench G̃ acting at the lumbar joint (Eq. 4.6 and Appendix B step 1); the
  other entries are the joint torques T̃m that go with that fictitious pelvis wrench.
* :func:`joint_torques` — RNEA with given foot wrenches applied as external forces on the
  feet: the actual joint torques (Appendix B). When the foot wrenches add up to G̃ the
  remaining root wrench is zero — the dynamic-consistency property of CFP.

How G̃ is shared between the feet is :mod:`gaitlib.kinetics.sharing`; the support phases are
:func:`gaitlib.motion.events.support_phases`. All wrenches are on the subject, lab frame (see
:mod:`gaitlib`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from gaitlib.core.rotations import axis_rotations, quaternion_matrices, skew
from gaitlib.kinetics.wrench import Wrench
from gaitlib.motion.coordinates import Motion

__all__ = [
    "torques_per_method",
    "FOOT_JOINT",
    "foot_com_positions",
    "IDAResult",
    "frame_positions",
    "inverse_dynamics",
    "joint_torques",
    "rmse",
]

#: Foot joint (ankle) and foot COM frame of each side in the trial model.
FOOT_JOINT = {"left": "ankle_l", "right": "ankle_r"}
ANKLE_FRAME = {"left": "J_ankle_l", "right": "J_ankle_r"}


@dataclass(frozen=True)
class IDAResult:
    """Output of :func:`inverse_dynamics`.

    Attributes
    ----------
    total : Wrench
        G̃: total external wrench on the subject (force and moment about the lumbar joint J1).
    tau_tilde : ndarray, shape (n, nv)
        RNEA generalized forces (root entries = G̃ in the pelvis frame; the rest = T̃m).
    lumbar_m : ndarray, shape (n, 3)
        Lumbar-joint position; ``ground_point_m`` is its projection on the floor (z = 0).
    """

    total: Wrench
    tau_tilde: np.ndarray
    lumbar_m: np.ndarray

    @property
    def ground_point_m(self) -> np.ndarray:
        p = self.lumbar_m.copy()
        p[:, 2] = 0.0
        return p


def inverse_dynamics(model: pin.Model, motion: Motion) -> IDAResult:
    """RNEA over a motion; the root's generalized force is the total external wrench G̃.

    For a free-flyer, ``τ[:6]`` is the spatial force (f, n) in the root joint frame about its
    origin; rotated to the lab it is the wrench an actuator between the ground and the pelvis
    would have to exert — the resultant of every foot–ground contact (thesis Eq. 4.6,
    Appendix B). Uses Pinocchio's gravity (0, 0, −9.81) m/s².
    """
    if model.joints[1].nq != 7:
        raise ValueError(f"model {model.name!r}: the root joint must be a free-flyer")
    if not model.jointPlacements[1].isIdentity():
        raise ValueError(f"model {model.name!r}: the root joint placement must be the identity")
    data = model.createData()
    n = len(motion.t_s)
    tau = np.zeros((n, model.nv))
    for k in range(n):
        tau[k] = pin.rnea(model, data, motion.q[k], motion.v[k], motion.a[k])
    # the root placement is q's own translation and unit quaternion (x, y, z, w)
    lumbar = motion.q[:, :3].copy()
    R = quaternion_matrices(motion.q[:, 3:7])
    F = np.einsum("nij,nj->ni", R, tau[:, :3])
    M = np.einsum("nij,nj->ni", R, tau[:, 3:6])
    return IDAResult(total=Wrench(F, M, lumbar), tau_tilde=tau, lumbar_m=lumbar)


def frame_positions(model: pin.Model, q: np.ndarray, frame: str) -> np.ndarray:
    """World position of a frame over a configuration history, shape (n, 3)."""
    data = model.createData()
    fid = model.getFrameId(frame)
    if fid >= model.nframes:
        raise KeyError(f"model {model.name!r} has no frame {frame!r}")
    placements = _joint_placements(model, q)
    if placements is not None:  # all frames at once
        f = model.frames[fid]
        R, p = placements
        if f.parentJoint == 0:
            return np.tile(f.placement.translation, (len(R), 1))
        return p[:, f.parentJoint - 1] + R[:, f.parentJoint - 1] @ f.placement.translation
    out = np.zeros((len(q), 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        out[k] = data.oMf[fid].translation
    return out


def _joint_placements(model: pin.Model, q: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """World rotations (n, nj, 3, 3) and origins (n, nj, 3) of the joints over q (n, nq) by
    array forward kinematics, for a free-flyer + spherical-joint model; None for other models."""
    from gaitlib.body.batch_kinematics import joint_placements_batch, joint_tree

    tree = joint_tree(model)
    return None if tree is None else joint_placements_batch(tree, np.atleast_2d(np.asarray(q, dtype=float)))


def foot_com_positions(model: pin.Model, q: np.ndarray, side: str) -> np.ndarray:
    """Centre of mass of a whole foot (the bodies of the subtree of its ankle joint: one
    segment, or hindfoot + forefoot), world frame, shape (n, 3). Works on every model with an
    ``ankle_r``/``ankle_l`` joint."""
    data = model.createData()
    jid = model.getJointId(FOOT_JOINT[side])
    if jid >= model.njoints:
        raise KeyError(f"model {model.name!r} has no joint {FOOT_JOINT[side]!r}")
    bodies = list(model.subtrees[jid])
    masses = np.array([model.inertias[j].mass for j in bodies])
    placements = _joint_placements(model, q)
    if placements is not None:  # all frames at once
        R, p = placements
        coms = np.stack([p[:, j - 1] + R[:, j - 1] @ model.inertias[j].lever for j in bodies], axis=1)
        return np.einsum("j,njk->nk", masses, coms) / masses.sum()
    out = np.zeros((len(q), 3))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        coms = np.array([data.oMi[j].act(model.inertias[j].lever) for j in bodies])
        out[k] = masses @ coms / masses.sum()
    return out


def joint_torques(model: pin.Model, motion: Motion, foot_wrenches: dict[str, Wrench], *,
                  closed_form: bool = True, motion_torques: np.ndarray | None = None) -> np.ndarray:
    """RNEA with the foot wrenches as external forces on the feet (Appendix B).

    ``closed_form=False``: one kinematics pass per frame (``forwardKinematics`` and the two
    ankle frames' placements), the foot wrenches moved to the ankle joint centres and rotated
    into the foot joint frames, then ``rnea`` with them as ``fext``. The arithmetic is that of
    the three-pass version it replaces (``tests/reference.py``), so the output is identical to
    the last bit.

    ``closed_form=True`` (default): RNEA is linear in the external forces, so the torques are those
    of the motion alone (one ``pinocchio.rnea`` per frame, no external force) minus the foot
    wrenches carried to every joint between the root and each foot:

    ``τ = RNEA(q, v, a) − Σ_feet Σ_{i ∈ root→foot} S_iᵀ ⁱX*_o f_foot``

    where ``ⁱX*_o f`` is the foot wrench, moment taken about joint i's origin, in joint i's
    axes, and ``S_i`` the joint's motion subspace (free-flyer: all six; spherical: the
    moment; revolute: the moment about its axis) — Appendix B's bottom-up recursion
    written in closed form: the foot wrench is carried down the chain from the lab to the
    foot, one joint placement and joint rotation at a time, for the whole motion at once
    (free-flyer, spherical and one-axis revolute joints); the only per-frame kinematics
    pass is the one inside ``rnea``, and none at all when ``motion_torques`` gives
    ``RNEA(q, v, a)`` already (:attr:`IDAResult.tau_tilde` of :func:`inverse_dynamics`, as
    :func:`gaitlib.kinetics.pipeline.run_ida` passes it). About 3× faster than the per-frame ``fext``
    path without ``motion_torques``, equal to it to rounding (≈1e-13 N·m), not to the bit.
    Models with other joint types on a foot path, and motions of fewer than 8 frames (a
    stream's single frame), take the per-frame path.

    Parameters
    ----------
    model : pin.Model
        Free-flyer root; the feet are the joints :data:`FOOT_JOINT`, their joint centres
        the frames :data:`ANKLE_FRAME`.
    motion : Motion
        q (n, nq), v (n, nv), a (n, nv).
    foot_wrenches : dict
        ``{"left": Wrench, "right": Wrench}``, each (n, 3) force (N) and moment (N·m, any
        moment point) on the foot, lab frame; a zero wrench is a foot in the air. Frames
        where a foot wrench is NaN (not shared) give NaN torques.
    closed_form : bool
        Use the array formulation above (default); ``False``: the per-frame ``fext`` path.
    motion_torques : ndarray (n, nv), optional
        ``RNEA(q, v, a)`` of the same motion without external forces (``inverse_dynamics(model,
        motion).tau_tilde``), reused by the closed form instead of recomputed.

    Returns
    -------
    ndarray, shape (n, nv)
        Root entries: the wrench still missing at the pelvis (zero when the feet carry all of
        G̃); joint entries: torque exerted by the parent on the child segment about the child
        frame's axes (spherical joints: x, y, z of the distal segment), N·m.
    """
    n = len(motion.t_s)
    for side in foot_wrenches:
        if side not in FOOT_JOINT:
            raise KeyError(f"foot_wrenches: unknown side {side!r}; use {sorted(FOOT_JOINT)}")
        if model.getJointId(FOOT_JOINT[side]) >= model.njoints:
            raise KeyError(f"model {model.name!r} has no foot joint {FOOT_JOINT[side]!r}")
    valid = np.ones(n, dtype=bool)
    for side, w in foot_wrenches.items():
        if np.shape(w.force_N) != (n, 3) or np.shape(w.moment_Nm) != (n, 3):
            raise ValueError(f"foot_wrenches[{side!r}]: force and moment must be ({n}, 3) like the motion, "
                             f"got {np.shape(w.force_N)} and {np.shape(w.moment_Nm)}")
        valid &= np.isfinite(w.force_N).all(axis=1) & np.isfinite(w.moment_Nm).all(axis=1)
        valid &= np.isfinite(np.broadcast_to(w.point_m, (n, 3))).all(axis=1)
    tau = np.full((n, model.nv), np.nan)
    rows = np.flatnonzero(valid)
    if rows.size == 0:
        return tau
    foot = {side: model.getJointId(FOOT_JOINT[side]) for side in foot_wrenches}
    path = _joint_paths(model, list(foot.values()))
    if (not closed_form or rows.size < _CLOSED_FORM_MIN_FRAMES
            or not all(model.joints[j].shortname() in _CLOSED_FORM for j in path)):
        return _joint_torques_one_pass(model, motion, foot_wrenches, foot)
    q, v, a = motion.q, motion.v, motion.a
    if motion_torques is not None:
        if np.shape(motion_torques) != (n, model.nv):
            raise ValueError(f"motion_torques must be ({n}, {model.nv}) like the motion, got {np.shape(motion_torques)}")
        tau[rows] = np.asarray(motion_torques, dtype=float)[rows]
    else:
        data = model.createData()
        for k in rows:
            tau[k] = pin.rnea(model, data, q[k], v[k], a[k])
    rot = _joint_rotations(model, q[rows], path)
    carried = np.zeros((rows.size, model.nv))  # Σ Sᵀ f of the feet, subtracted at the end
    for side, w in foot_wrenches.items():
        chain = _joint_paths(model, [foot[side]])
        force = w.force_N[rows]
        # moment about the universe origin: the root's placement origin is taken from there
        moment = w.moment_Nm[rows] + np.cross(np.broadcast_to(w.point_m, (n, 3))[rows], force)
        for j in chain:
            # (force, moment) are in the parent joint's frame, moment about its origin
            jm = model.joints[j]
            kind = jm.shortname()
            placement = model.jointPlacements[j]
            # moment about the placement origin t: M − t × F = M + F · [t]ₓ (row vectors)
            moment = moment + force @ skew(placement.translation)
            if not np.array_equal(placement.rotation, np.eye(3)):
                force, moment = force @ placement.rotation, moment @ placement.rotation
            if kind == "JointModelFreeFlyer":  # the joint's own translation, in the placement frame
                moment = moment - np.cross(q[rows, jm.idx_q:jm.idx_q + 3], force)
            R = rot[j]
            force = np.einsum("nij,ni->nj", R, force)  # Rᵀ f: into the joint's own frame
            moment = np.einsum("nij,ni->nj", R, moment)
            iv = jm.idx_v
            if kind == "JointModelFreeFlyer":
                carried[:, iv:iv + 3] += force
                carried[:, iv + 3:iv + 6] += moment
            elif kind == "JointModelSpherical":
                carried[:, iv:iv + 3] += moment
            else:
                carried[:, iv] += moment[:, _REVOLUTE_AXIS[kind]]
    tau[rows] -= carried
    return tau


#: Axis index of Pinocchio's one-axis revolute joints.
_REVOLUTE_AXIS = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}
#: Below this many frames (e.g. one frame of a stream) the per-frame ``fext`` path is cheaper
#: than the array operations of the closed form.
_CLOSED_FORM_MIN_FRAMES = 8
#: Joint types whose placement and motion subspace :func:`joint_torques` writes in closed form.
_CLOSED_FORM = ("JointModelFreeFlyer", "JointModelSpherical", *_REVOLUTE_AXIS)


def _joint_torques_one_pass(model: pin.Model, motion: Motion, foot_wrenches: dict[str, Wrench],
                            foot: dict[str, int]) -> np.ndarray:
    """:func:`joint_torques` for any joint types, one kinematics pass per frame: the ankle
    frames' positions and the foot joints' rotations from one ``forwardKinematics``, then
    ``rnea`` with the foot wrenches (moved to the ankle joint centres, in the foot joint
    frames: ``Rᵀ f``, ``Rᵀ m``) as ``fext``. Same operations as the three-pass reference;
    the rotations are applied by one stacked ``matmul`` per foot, which gives the same bits
    as the reference's per-frame ``R.T @ f`` (the same matmul kernel; tested)."""
    data = model.createData()
    n = len(motion.t_s)
    fids = {side: model.getFrameId(ANKLE_FRAME[side]) for side in foot_wrenches}
    ankle = {side: np.zeros((n, 3)) for side in foot_wrenches}
    rotation_t = {side: np.zeros((n, 3, 3)) for side in foot_wrenches}  # Rᵀ of each foot joint
    for k in range(n):
        pin.forwardKinematics(model, data, motion.q[k])
        for side, fid in fids.items():
            ankle[side][k] = pin.updateFramePlacement(model, data, fid).translation
            rotation_t[side][k] = data.oMi[foot[side]].rotation.T
    tau = np.zeros((n, model.nv))
    valid = np.ones(n, dtype=bool)
    local = {}
    for side, w in foot_wrenches.items():
        at = w.at(ankle[side])
        valid &= np.isfinite(at.force_N).all(axis=1) & np.isfinite(at.moment_Nm).all(axis=1)
        local[side] = ((rotation_t[side] @ at.force_N[:, :, None])[:, :, 0],
                       (rotation_t[side] @ at.moment_Nm[:, :, None])[:, :, 0])
    tau[~valid] = np.nan
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    for k in np.flatnonzero(valid):
        for side, j in foot.items():
            fext[j] = pin.Force(local[side][0][k], local[side][1][k])
        tau[k] = pin.rnea(model, data, motion.q[k], motion.v[k], motion.a[k], fext)
    return tau


def _joint_paths(model: pin.Model, joints: Sequence[int]) -> list[int]:
    """Every joint between the root and the given joints, parents before children."""
    on_path: set[int] = set()
    for j in joints:
        while j > 0:
            on_path.add(j)
            j = model.parents[j]
    return sorted(on_path)


def _joint_rotations(model: pin.Model, q: np.ndarray, joints: Sequence[int]) -> dict[int, np.ndarray]:
    """Rotation (n, 3, 3) of each joint's own motion ``M_J(q_i)`` (free-flyer, spherical or
    one-axis revolute) over a configuration history q (n, nq), all quaternion joints at once."""
    n = len(q)
    quat = {j: model.joints[j].idx_q + (3 if model.joints[j].nq == 7 else 0)
            for j in joints if model.joints[j].shortname() in ("JointModelFreeFlyer", "JointModelSpherical")}
    out: dict[int, np.ndarray] = {}
    if quat:
        cols = np.concatenate([np.arange(c, c + 4) for c in quat.values()])
        rot = quaternion_matrices(q[:, cols].reshape(n, len(quat), 4))
        out = {j: rot[:, i] for i, j in enumerate(quat)}
    for j in joints:
        if j not in out:
            out[j] = axis_rotations(_REVOLUTE_AXIS[model.joints[j].shortname()], q[:, model.joints[j].idx_q])
    return out


def rmse(reference: np.ndarray, value: np.ndarray, *, axis: int = 0) -> np.ndarray:
    """Root-mean-square error, Eq. (4.7), ignoring NaN rows (NaN, silently, where every row is NaN)."""
    import warnings

    d = np.asarray(value, float) - np.asarray(reference, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "Mean of empty slice" on an all-NaN column
        return np.sqrt(np.nanmean(d**2, axis=axis))


def torques_per_method(model: pin.Model, motion: Motion, sharing: dict, ida: IDAResult, *,
                       unmeasured: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """:func:`joint_torques` (n, nv) for each sharing method's foot wrenches, on the IDA's own
    RNEA; NaN on the ``unmeasured`` frames (n,) bool, where a body's pose was held, not measured."""
    torques = {m: joint_torques(model, motion, s.feet, motion_torques=ida.tau_tilde) for m, s in sharing.items()}
    if unmeasured is not None and unmeasured.any():
        for tau in torques.values():
            tau[unmeasured] = np.nan
    return torques
