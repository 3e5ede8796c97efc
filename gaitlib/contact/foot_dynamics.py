"""A single foot as a free rigid body (thesis Section 6.2.2, groundwork for the forward-dynamics
identification of the contact model).

The thesis's forward-dynamics approach simulates one foot, driven by the ankle joint force and
torque of the whole-body inverse dynamics, by gravity and by the contact-model forces. Here the
foot of the trial model becomes the only body of a Pinocchio model with a free-flyer root at the
ankle joint centre (same inertia, same frame), so that ``pin.aba`` gives its acceleration under
any lab-frame wrench. ``tests/test_foot_dynamics.py`` checks it against the Newton–Euler
equations written by hand.

Conventions as in :mod:`gaitlib`; a wrench is (force, moment about the ankle joint centre) in the
lab frame, exerted on the foot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["ankle_wrench", "build_foot_model", "foot_acceleration", "foot_model_from_trial", "foot_state"]


def build_foot_model(inertia: pin.Inertia, *, gravity_mps2: float = 9.81, name: str = "foot") -> pin.Model:
    """One rigid body on a free-flyer root whose frame is the foot (ankle) frame.

    Parameters
    ----------
    inertia : pinocchio.Inertia
        Mass (kg), COM (m) and rotational inertia about the COM (kg·m²), in the foot frame.
    gravity_mps2 : float
        Magnitude of gravity along −Z.
    """
    model = pin.Model()
    model.name = name
    model.gravity.linear = np.array([0.0, 0.0, -gravity_mps2])
    jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), f"{name}_root")
    model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
    model.addBodyFrame(name, jid, pin.SE3.Identity(), 0)
    return model


def foot_model_from_trial(model: pin.Model, side: str) -> pin.Model:
    """The foot of a trial model (joint ``ankle_<s>``) as a free body (:func:`build_foot_model`).

    Raises
    ------
    KeyError
        If the model has no ``ankle_<s>`` joint.
    """
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', not {side!r}")
    joint = f"ankle_{side[0]}"
    jid = model.getJointId(joint)
    if jid >= model.njoints:
        raise KeyError(f"model {model.name!r} has no joint {joint!r}")
    return build_foot_model(model.inertias[jid], gravity_mps2=-float(model.gravity.linear[2]), name=f"foot_{side[0]}")


def foot_acceleration(model: pin.Model, q: np.ndarray, v: np.ndarray, force_N: np.ndarray, moment_Nm: np.ndarray) -> np.ndarray:
    """Generalised acceleration (6,) of the free foot under a lab-frame wrench about its origin.

    Parameters
    ----------
    q : ndarray, shape (7,)
        Origin position (lab) and unit quaternion (x, y, z, w).
    v : ndarray, shape (6,)
        Pinocchio free-flyer velocity (linear and angular, foot frame).
    force_N, moment_Nm : ndarray, shape (3,)
        Total external wrench on the foot except gravity (ankle joint wrench + contact), lab
        frame, moment about the foot origin.

    Returns
    -------
    ndarray, shape (6,)
        ``pin.aba`` spatial acceleration in the foot frame.
    """
    data = model.createData()
    R = pin.Quaternion(np.asarray(q[3:7], float)).toRotationMatrix()
    fext = pin.StdVec_Force()
    fext.append(pin.Force.Zero())
    fext.append(pin.Force(R.T @ np.asarray(force_N, float), R.T @ np.asarray(moment_Nm, float)))
    return pin.aba(model, data, np.asarray(q, float), np.asarray(v, float), np.zeros(6), fext)


def foot_state(model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The foot's free-flyer state (q (n, 7), v (n, 6), a (n, 6)) from a whole-body motion of
    the trial model: placement of the ``ankle_<s>`` joint frame (position, quaternion x y z w),
    its spatial velocity and acceleration in that frame."""
    jid = model.getJointId(f"ankle_{side[0]}")
    if jid >= model.njoints:
        raise KeyError(f"model {model.name!r} has no joint 'ankle_{side[0]}'")
    data = model.createData()
    n = len(q)
    Q, V, A = np.zeros((n, 7)), np.zeros((n, 6)), np.zeros((n, 6))
    for k in range(n):
        pin.forwardKinematics(model, data, q[k], v[k], a[k])
        M = data.oMi[jid]
        Q[k] = np.concatenate([M.translation, pin.Quaternion(M.rotation).coeffs()])
        V[k], A[k] = data.v[jid].vector, data.a[jid].vector
    return Q, V, A


def ankle_wrench(foot_model: pin.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray, ground_force_N: np.ndarray,
                 ground_moment_Nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The wrench the shank exerts on the foot through the ankle (the input of the thesis's
    forward-dynamics approach, Table 6.1), by Newton–Euler on the foot: what its measured motion
    needs (``rnea``) minus what the ground supplies.

    Parameters
    ----------
    q, v, a : ndarray, shapes (n, 7), (n, 6), (n, 6)
        Foot free-flyer state (:func:`foot_state`).
    ground_force_N, ground_moment_Nm : ndarray, shape (n, 3)
        Ground wrench on the foot, lab frame, moment about the foot origin (ankle joint centre).

    Returns
    -------
    force_N, moment_Nm : ndarray, shape (n, 3)
        Lab frame, moment about the ankle joint centre.
    """
    data = foot_model.createData()
    n = len(q)
    F, M = np.zeros((n, 3)), np.zeros((n, 3))
    for k in range(n):
        tau = pin.rnea(foot_model, data, q[k], v[k], a[k])
        R = pin.Quaternion(q[k, 3:7]).toRotationMatrix()
        F[k] = R @ tau[:3] - ground_force_N[k]
        M[k] = R @ tau[3:] - ground_moment_Nm[k]
    return F, M
