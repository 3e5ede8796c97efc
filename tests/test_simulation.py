"""Orchestration of the forward-dynamics experiment (gaitlib.simulation.tracking).

The integrators themselves are tested in tests/test_fdyn.py (momentum and energy in free flight,
agreement with solve_ivp Radau, Newton tangent against finite differences).  Here: on a
synthetic motion of the trial model whose inputs are exact — joint torques from RNEA with a
known split of the total wrench between the feet — the open-loop simulation must give the motion
back, the PD must have nothing to do, and the two ways of holding the joint torques must agree
on the measured motion.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.simulation import tracking as sim
from gaitlib.body.anthropometry import bsp_trial, trial_geometry
from gaitlib.motion.coordinates import Motion
from gaitlib.kinetics.inverse_dynamics import inverse_dynamics
from gaitlib.body.model import build_trial_model, reference_configuration
from gaitlib.kinetics.wrench import Wrench

GEO = trial_geometry(1.72)


@pytest.fixture(scope="module")
def model() -> pin.Model:
    return build_trial_model(bsp_trial(55.33, 1.72, geometry=GEO), geometry=GEO)


def _fixed_axis_motion(model: pin.Model, t: np.ndarray, seed: int = 3) -> Motion:
    """Smooth motion with exact derivatives: pelvis translation p(t) = p0 + Σ sines, and every
    rotation (root and joints) exp(θ_j(t) n_j) about a fixed unit axis n_j, so that the local
    angular velocity is θ̇ n and its rate θ̈ n; the free-flyer's linear velocity is Rᵀṗ and its
    rate Rᵀp̈ − ω × Rᵀṗ (Pinocchio's convention)."""
    rng = np.random.default_rng(seed)
    q0 = reference_configuration(model, root_position_m=(0.0, 0.0, 1.0))
    nj = model.njoints - 1
    axes = rng.normal(size=(nj, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    amp, w, ph = rng.uniform(0.05, 0.2, nj), rng.uniform(2.0, 6.0, nj), rng.uniform(0, 2 * np.pi, nj)
    pa, pw, pp = rng.uniform(0.01, 0.05, 3), rng.uniform(2.0, 6.0, 3), rng.uniform(0, 2 * np.pi, 3)
    n = t.size
    q, v, a = np.tile(q0, (n, 1)), np.zeros((n, model.nv)), np.zeros((n, model.nv))
    for k, tk in enumerate(t):
        th = amp * (np.sin(w * tk + ph) - np.sin(ph))
        dth = amp * w * np.cos(w * tk + ph)
        ddth = -amp * w**2 * np.sin(w * tk + ph)
        p = q0[:3] + pa * np.sin(pw * tk + pp)
        dp, ddp = pa * pw * np.cos(pw * tk + pp), -pa * pw**2 * np.sin(pw * tk + pp)
        for j in range(1, model.njoints):
            jm = model.joints[j]
            R = pin.exp3(th[j - 1] * axes[j - 1])
            quat = pin.Quaternion(R).coeffs()  # x y z w
            om, dom = dth[j - 1] * axes[j - 1], ddth[j - 1] * axes[j - 1]
            if j == 1:
                q[k, :3], q[k, 3:7] = p, quat
                vl = R.T @ dp
                v[k, :3], v[k, 3:6] = vl, om
                a[k, :3], a[k, 3:6] = R.T @ ddp - np.cross(om, vl), dom
            else:
                q[k, jm.idx_q : jm.idx_q + 4] = quat
                v[k, jm.idx_v : jm.idx_v + 3], a[k, jm.idx_v : jm.idx_v + 3] = om, dom
    return Motion(t, q, v, a)


def _exact_inputs(model: pin.Model, motion: Motion) -> sim.DrivingInputs:
    """G̃ of the motion split smoothly between the feet: s(t) on the left, 1 − s(t) on the right."""
    ida = inverse_dynamics(model, motion)
    total = ida.total.at(ida.ground_point_m)
    s = 0.5 + 0.4 * np.sin(3.0 * motion.t_s)
    feet = {"left": total.scaled(s), "right": total.scaled(1.0 - s)}
    return sim.inputs_from_wrenches(model, motion, feet, method="exact")


@pytest.fixture(scope="module")
def exact(model):
    t = np.round(np.arange(0.0, 0.5 + 1e-9, 1e-3), 12)
    motion = _fixed_axis_motion(model, t)
    return _exact_inputs(model, motion)


@pytest.fixture(scope="module")
def model_g0() -> pin.Model:
    """The trial model without gravity: the force-driven body then has no buckling instability."""
    m = build_trial_model(bsp_trial(55.33, 1.72, geometry=GEO), geometry=GEO)
    m.gravity.linear[:] = 0.0
    return m


@pytest.fixture(scope="module")
def exact_g0(model_g0):
    t = np.round(np.arange(0.0, 0.5 + 1e-9, 1e-3), 12)
    return _exact_inputs(model_g0, _fixed_axis_motion(model_g0, t))


def test_synthetic_motion_is_consistent(model, exact):
    """The finite-difference velocity of q matches v (the motion's derivatives are exact)."""
    m = exact.measured
    fd = pin.difference(model, m.q[100], m.q[102]) / (m.t_s[102] - m.t_s[100])
    assert np.abs(fd - m.v[101]).max() < 1e-3 * max(1.0, np.abs(m.v[101]).max())
    assert np.abs(exact.root_residual).max() < 1e-9  # the split adds up to G̃
    assert exact.defined


def test_open_loop_gives_the_motion_back_over_half_a_second(model_g0, exact_g0):
    """No gravity, torques as lab couples: 0.5 s at 1 ms stays on the motion to 1e-4."""
    run = sim.simulate(model_g0, exact_g0, step_s=1e-3, joint_moments="lab")
    assert run.completed
    assert np.abs(run.tangent_error).max() < 1e-4
    assert run.pelvis_error_m.max() < 1e-5
    assert math.isinf(run.time_to(angle_rad=math.radians(1.0)))
    assert run.trajectory.newton_iterations.max() <= 5


@pytest.mark.parametrize("joint_moments", ["lab", "joint"])
def test_open_loop_under_gravity_stays_close_at_first(model, exact, joint_moments):
    """Under gravity the force-driven body is unstable (see the chapter): the first 0.1 s
    still reproduce the motion to 1e-4, for either way of holding the joint torques."""
    short = sim.inputs_from_wrenches(
        model, exact.measured.select(slice(0, 101)),
        {s: Wrench(exact.ankle_force_N[s][:101], exact.ankle_moment_Nm[s][:101],
                   sim.frame_positions(model, exact.measured.q[:101], sim.ANKLE_FRAME[s])) for s in ("left", "right")},
        method="exact")  # fmt: skip
    run = sim.simulate(model, short, step_s=1e-3, joint_moments=joint_moments)
    assert run.completed
    assert np.abs(run.tangent_error).max() < 1e-4


def test_pd_effort_is_negligible_on_exact_inputs(model, exact):
    run = sim.simulate(model, exact, controlled=True, step_s=1e-3)
    eff, inp = run.max_effort(), run.max_input()
    assert eff["force_N"] < 1e-5 * inp["force_N"] and eff["torque_Nm"] < 1e-4 * inp["torque_Nm"]
    assert run.max_error()["angle_rad"] < 1e-5


def test_inconsistent_inputs_need_the_controller(model_g0, exact_g0):
    """A 20 N fore-aft error on the left foot (not in the joint torques): the open loop loses
    the motion within the half second (1° off), and the PD effort rises to newtons."""
    ex = exact_g0
    bad = sim.DrivingInputs(ex.method, ex.measured, ex.torque, ex.root_residual,
                            {**ex.ankle_force_N, "left": ex.ankle_force_N["left"] + [20.0, 0.0, 0.0]},
                            ex.ankle_moment_Nm)  # fmt: skip
    ol = sim.simulate(model_g0, bad, step_s=1e-3)
    assert ol.time_to(angle_rad=math.radians(1.0)) < 0.5
    pd = sim.simulate(model_g0, bad, controlled=True, step_s=1e-3)
    assert pd.max_effort()["force_N"] > 1.0


def test_joint_and_lab_torques_agree_on_the_measured_motion(model, exact):
    k = 137
    t, q, v = exact.t_s[k], exact.measured.q[k], exact.measured.v[k]
    a_joint = sim.build_problem(model, exact, joint_moments="joint").acceleration(t, q, v)
    a_lab = sim.build_problem(model, exact, joint_moments="lab").acceleration(t, q, v)
    np.testing.assert_allclose(a_lab, a_joint, atol=1e-8)
    np.testing.assert_allclose(a_lab, exact.measured.a[k], atol=1e-7)


def test_time_to_threshold_on_a_hand_made_series():
    t = np.linspace(0.0, 1.0, 11)
    e = np.array([0, 0.1, 0.2, 0.5, 0.9, 1.0, 1.2, 0.8, 3.0, 5.0, 9.0])
    assert sim.time_to_threshold(t, e, 1.0) == pytest.approx(0.6)  # strictly above 1.0 first at t = 0.6
    assert sim.time_to_threshold(t, e, 0.05) == pytest.approx(0.1)
    assert math.isinf(sim.time_to_threshold(t, e, 10.0))
    e_nan = e.copy()
    e_nan[2] = np.nan  # a failed evaluation counts as exceeded
    assert sim.time_to_threshold(t, e_nan, 1.0) == pytest.approx(0.2)
    with pytest.raises(sim.SimulationInputError):
        sim.time_to_threshold(t, e[:-1], 1.0)


def test_flexion_angles_of_a_pure_flexion(model):
    q = reference_configuration(model, root_position_m=(0, 0, 1))
    for label, joint, sign in sim.FLEXION_JOINTS:
        qq = q.copy()
        i = model.joints[model.getJointId(joint)].idx_q
        qq[i : i + 4] = pin.Quaternion(pin.exp3(np.array([0.1, 0.3, -0.05]) * 0 + np.array([0, 0.3, 0]))).coeffs()
        ang = sim.flexion_angles(model, qq[None])[0]
        c = [x[0] for x in sim.FLEXION_JOINTS].index(label)
        assert ang[c] == pytest.approx(sign * 0.3)
        assert np.abs(np.delete(ang, c)).max() < 1e-12


def test_bad_inputs_are_rejected(model, exact):
    nan_torque = exact.torque.copy()
    nan_torque[10, 9] = np.nan
    bad = sim.DrivingInputs("x", exact.measured, nan_torque, exact.root_residual, exact.ankle_force_N,
                            exact.ankle_moment_Nm)  # fmt: skip
    with pytest.raises(sim.SimulationInputError, match="not finite"):
        sim.simulate(model, bad)
    with pytest.raises(sim.SimulationInputError, match="grid"):
        sim.simulate(model, exact, step_s=1e-2)
    with pytest.raises(sim.SimulationInputError, match="joint_moments"):
        sim.AnkleWrenchForces(model, exact, joint_moments="body")


def test_grid_series_interpolates_between_samples():
    g = sim.GridSeries(np.array([0.0, 0.1, 0.2]), np.array([[0.0], [1.0], [4.0]]))
    assert g(0.1)[0] == 1.0 and g(0.15)[0] == pytest.approx(2.5) and g(0.3)[0] == 4.0


@pytest.mark.parametrize("joint_moments", ["lab", "joint"])
def test_pelvis_driven_inputs_reproduce_the_accelerations(model, exact, joint_moments):
    """The unshared IDA (G̃ on the pelvis + T̃m, no foot wrenches) gives back the measured
    accelerations on the measured state (Eq. 4.6), either way of holding the joint torques."""
    meas = exact.measured
    inputs = sim.pelvis_driven_inputs(meas, inverse_dynamics(model, meas))
    assert inputs.defined and np.abs(inputs.torque[:, :6]).max() == 0.0
    assert all(np.abs(f).max() == 0.0 for f in inputs.ankle_force_N.values())
    problem = sim.build_problem(model, inputs, joint_moments=joint_moments)
    for k in (0, 137, 400):
        a = problem.acceleration(meas.t_s[k], meas.q[k], meas.v[k])
        np.testing.assert_allclose(a, meas.a[k], atol=1e-7)


def test_pelvis_driven_open_loop_gives_the_motion_back(model_g0, exact_g0):
    meas = exact_g0.measured
    run = sim.simulate(model_g0, sim.pelvis_driven_inputs(meas, inverse_dynamics(model_g0, meas)), step_s=1e-3)
    assert run.completed
    assert np.abs(run.tangent_error).max() < 1e-4


def test_extended_window_and_stride_fractions():
    w = sim.StrideWindow("left", 1.0, 2.1)
    ext = sim.extended_window(w, 2.0, end_limit_s=10.0)
    assert (ext.start_s, ext.end_s) == (1.0, 3.2)
    assert sim.extended_window(w, 2.0, end_limit_s=2.5).end_s == 2.5
