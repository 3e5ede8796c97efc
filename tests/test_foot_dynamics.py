"""The free foot of Section 6.2.2 against the Newton–Euler equations by hand."""

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.contact.foot_dynamics import build_foot_model, foot_acceleration


def test_free_foot_obeys_newton_euler():
    """Free-body diagram: the foot (mass m, COM c from the origin O, inertia I_G) under gravity
    m g and a wrench (F, M_O) applied at O:

        m a_G = F + m g,     I_G ω̇ + ω × I_G ω = M_O + (O − G) × F   (body axes for the last),

    and the origin's classical acceleration a_O = a_G + ω̇ × (O − G) + ω × (ω × (O − G))."""
    rng = np.random.default_rng(4)
    c = np.array([0.05, 0.0, -0.037])
    A = rng.standard_normal((3, 3))
    I_G = A @ A.T * 1e-3 + np.diag([7e-4, 3e-3, 3e-3])
    m = 0.76
    model = build_foot_model(pin.Inertia(m, c, I_G))
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(0.2, -0.4, 1.1))
    q = np.concatenate([[0.1, -0.05, 0.09], quat.coeffs()])
    v = np.array([0.3, -1.1, 0.2, 2.0, -3.0, 0.5])
    F, M = np.array([30.0, -12.0, 400.0]), np.array([4.0, 25.0, -2.0])
    a = foot_acceleration(model, q, v, F, M)

    R = quat.toRotationMatrix()
    g = np.array([0.0, 0.0, -9.81])
    w_b = v[3:]
    r_OG = R @ c
    a_G = F / m + g
    M_G_b = R.T @ (M + np.cross(-r_OG, F))
    wdot_b = np.linalg.solve(I_G, M_G_b - np.cross(w_b, I_G @ w_b))
    np.testing.assert_allclose(a[3:], wdot_b, rtol=1e-10, atol=1e-10)
    w, wdot = R @ w_b, R @ wdot_b
    a_O = a_G + np.cross(wdot, -r_OG) + np.cross(w, np.cross(w, -r_OG))
    # Pinocchio's spatial acceleration → classical acceleration of the origin: a + ω × v (body axes)
    a_O_pin = R @ (a[:3] + np.cross(w_b, v[:3]))
    np.testing.assert_allclose(a_O_pin, a_O, rtol=1e-10, atol=1e-10)


def test_foot_at_rest_held_by_its_weight_does_not_accelerate():
    model = build_foot_model(pin.Inertia(0.8, np.array([0.05, 0.0, -0.04]), np.diag([7e-4, 3e-3, 3e-3])))
    q = np.array([0, 0, 0.1, 0, 0, 0, 1.0])
    F = np.array([0.0, 0.0, 0.8 * 9.81])
    M = np.cross(np.array([0.05, 0.0, -0.04]), F)       # weight's moment cancelled about O
    np.testing.assert_allclose(foot_acceleration(model, q, np.zeros(6), F, M), 0.0, atol=1e-12)


def test_ankle_wrench_matches_the_whole_body_joint_torque(trial_ida):
    """Second formulation: the moment the shank exerts on the foot, from Newton–Euler on the
    foot alone with the CFP ground wrench, equals the ankle joint torque of the whole-body RNEA
    with the same foot wrenches (gaitlib.kinetics.inverse_dynamics.joint_torques), frame by frame; and driving
    the free foot with ankle + ground wrench reproduces its measured acceleration."""
    from gaitlib.contact.foot_dynamics import ankle_wrench, foot_model_from_trial, foot_state

    res = trial_ida
    side = "right"
    model, mo = res.model, res.motion
    sl = slice(100, 160)                                  # frames inside the CFP-shared part
    q, v, a = foot_state(model, mo.q[sl], mo.v[sl], mo.a[sl], side)
    ground = res.foot_wrench_at_ankle("cfp", side).select(sl)
    ok = np.isfinite(ground.force_N).all(axis=1)
    assert ok.sum() > 40
    foot = foot_model_from_trial(model, side)
    F, M = ankle_wrench(foot, q[ok], v[ok], a[ok], ground.force_N[ok], ground.moment_Nm[ok])
    jid = model.getJointId("ankle_r")
    tau = res.torques["cfp"][sl][ok, model.joints[jid].idx_v:model.joints[jid].idx_v + 3]
    R = np.array([pin.Quaternion(qq[3:7]).toRotationMatrix() for qq in q[ok]])
    local_M = np.einsum("nji,nj->ni", R, M)
    np.testing.assert_allclose(local_M, tau, atol=1e-8 * (1 + np.abs(tau).max()))
    assert np.abs(tau).max() > 10.0                       # a real ankle torque, not zeros
    k = 5
    acc = foot_acceleration(foot, q[ok][k], v[ok][k], F[k] + ground.force_N[ok][k], M[k] + ground.moment_Nm[ok][k])
    np.testing.assert_allclose(acc, a[ok][k], atol=1e-8)
