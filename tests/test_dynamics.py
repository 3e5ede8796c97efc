"""gaitlib.kinetics.inverse_dynamics: the IDA root wrench and foot-wrench joint torques against statics by hand."""

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.body.anthropometry import bsp_trial, trial_geometry
from gaitlib.motion.coordinates import Motion
from gaitlib.motion.events import Phase, support_phases
from gaitlib.kinetics.inverse_dynamics import inverse_dynamics, joint_torques, rmse
from gaitlib.io.trial import GaitEvent
from gaitlib.body.model import build_trial_model, reference_configuration
from gaitlib.kinetics.wrench import Wrench


@pytest.fixture(scope="module")
def model():
    g = trial_geometry(1.72)
    return build_trial_model(bsp_trial(55.33, 1.72, geometry=g), geometry=g)


def _static(model, n=3):
    q = np.tile(reference_configuration(model, root_position_m=(0.1, 0.2, 0.95)), (n, 1))
    return Motion(np.arange(n) * 0.01, q, np.zeros((n, model.nv)), np.zeros((n, model.nv)))


def test_static_root_wrench_is_the_weight_at_the_com(model):
    """Standing still: G̃ = (0, 0, m g), and about the COM its moment vanishes."""
    motion = _static(model)
    ida = inverse_dynamics(model, motion)
    data = model.createData()
    com = pin.centerOfMass(model, data, motion.q[0])
    mg = pin.computeTotalMass(model) * 9.81
    np.testing.assert_allclose(ida.total.force_N, np.tile([0, 0, mg], (3, 1)), atol=1e-9)
    np.testing.assert_allclose(ida.total.at(com).moment_Nm, 0.0, atol=1e-9)


def test_static_single_stance_ankle_torque_by_hand(model):
    """Standing on the right foot with the whole weight under it at point c: the shank's
    torque on the foot balances the ground moment and the foot's weight about the ankle:
    τ = −[(c − a) × W + (g_f − a) × (−m_f g)] with W = (0, 0, m g)."""
    motion = _static(model)
    data = model.createData()
    pin.framesForwardKinematics(model, data, motion.q[0])
    a = data.oMf[model.getFrameId("J_ankle_r")].translation
    gf = data.oMf[model.getFrameId("COM_foot_r")].translation
    c = np.array([a[0] + 0.03, a[1], 0.0])
    mg = pin.computeTotalMass(model) * 9.81
    mf = model.inertias[model.getJointId("ankle_r")].mass
    W = np.array([0, 0, mg])
    feet = {"right": Wrench(np.tile(W, (3, 1)), np.zeros((3, 3)), np.tile(c, (3, 1))),
            "left": Wrench(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))}
    tau = joint_torques(model, motion, feet)
    expected = -(np.cross(c - a, W) + np.cross(gf - a, [0, 0, -mf * 9.81]))
    iv = model.joints[model.getJointId("ankle_r")].idx_v
    np.testing.assert_allclose(tau[0, iv:iv + 3], expected, atol=1e-9)
    # the root still needs a pure couple: the weight at the COM against W at c
    com = pin.centerOfMass(model, data, motion.q[0])
    np.testing.assert_allclose(tau[0, :3], 0.0, atol=1e-9)
    assert np.linalg.norm(tau[0, 3:6]) == pytest.approx(mg * np.hypot(*(com - c)[:2]), rel=1e-9)


def test_feet_carrying_the_total_leave_no_root_wrench(model):
    """Any motion: give the IDA total to one foot → the remaining root wrench is zero."""
    rng = np.random.default_rng(0)
    n = 5
    q = np.array([pin.randomConfiguration(model, -0.3 * np.ones(model.nq), 0.3 * np.ones(model.nq)) for _ in range(n)])
    q[:, :3] = [0.0, 0.0, 0.9]
    for k in range(n):
        q[k] = pin.normalize(model, q[k])
    v = rng.normal(size=(n, model.nv))
    a = rng.normal(size=(n, model.nv))
    motion = Motion(np.arange(n) * 0.01, q, v, a)
    ida = inverse_dynamics(model, motion)
    half = Wrench(0.5 * ida.total.force_N, 0.5 * ida.total.moment_Nm, ida.total.point_m)
    tau = joint_torques(model, motion, {"right": half, "left": half})
    assert np.abs(tau[:, :6]).max() < 1e-9
    nan = Wrench(np.full((n, 3), np.nan), np.full((n, 3), np.nan), ida.total.point_m)
    assert np.isnan(joint_torques(model, motion, {"right": half, "left": nan})).all()


def test_support_phases_alternate():
    E = GaitEvent
    ev = [E(0.0, 0, "right", "foot_strike"), E(0.1, 0, "left", "foot_off"), E(0.5, 0, "left", "foot_strike"),
          E(0.6, 0, "right", "foot_off"), E(1.0, 0, "right", "foot_strike")]
    assert support_phases(ev) == [
        Phase("double", 0.0, 0.1, trailing="left", leading="right"),
        Phase("single", 0.1, 0.5, stance="right"),
        Phase("double", 0.5, 0.6, trailing="right", leading="left"),
        Phase("single", 0.6, 1.0, stance="left"),
    ]


def test_rmse_ignores_nan():
    assert rmse(np.array([1.0, np.nan, 3.0]), np.array([2.0, 5.0, 3.0])) == pytest.approx(np.sqrt(0.5))



def _random_q(model, n, rng):
    """Random configurations: unit quaternions for free-flyer / spherical joints, angles in
    (−1, 1) rad for one-axis joints, root 0.9 m up."""
    q = np.zeros((n, model.nq))
    for jm in model.joints[1:]:
        iq = jm.idx_q
        if jm.nq == 7:
            q[:, iq:iq + 3] = [0.1, -0.2, 0.9] + rng.normal(0, 0.05, (n, 3))
            quat = rng.normal(size=(n, 4))
            q[:, iq + 3:iq + 7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        elif jm.nq == 4:
            quat = rng.normal(size=(n, 4))
            q[:, iq:iq + 4] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        else:
            q[:, iq:iq + jm.nq] = rng.uniform(-1, 1, (n, jm.nq))
    return q


def _random_case(model, n, seed, *, nan_rows=()):
    rng = np.random.default_rng(seed)
    motion = Motion(np.arange(n) * 0.01, _random_q(model, n, rng), rng.normal(size=(n, model.nv)),
                    rng.normal(size=(n, model.nv)))
    feet = {}
    for side in ("left", "right"):
        f = rng.normal(0, 200, (n, 3))
        f[list(nan_rows)] = np.nan
        feet[side] = Wrench(f, rng.normal(0, 20, (n, 3)), rng.uniform(-1, 1, (n, 3)))
    return motion, feet


def _assert_same_torques(model, motion, feet):
    """Per-frame ``fext`` path: identical to the three-pass reference to the bit; closed form
    (the default), with and without the motion's own RNEA passed in: equal to rounding
    (1e-11 of the largest torque)."""
    from reference import joint_torques_three_passes

    slow = joint_torques_three_passes(model, motion, feet)
    assert np.isfinite(slow).any()
    np.testing.assert_array_equal(joint_torques(model, motion, feet, closed_form=False), slow)
    fast = joint_torques(model, motion, feet)
    np.testing.assert_array_equal(fast, joint_torques(model, motion, feet, closed_form=True))
    rnea = np.array([pin.rnea(model, model.createData(), *x) for x in zip(motion.q, motion.v, motion.a)])
    reused = joint_torques(model, motion, feet, motion_torques=rnea)
    scale = np.nanmax(np.abs(slow))
    for tau in (fast, reused):
        np.testing.assert_array_equal(np.isnan(tau), np.isnan(slow))
        assert np.nanmax(np.abs(tau - slow)) < 1e-11 * scale, np.nanmax(np.abs(tau - slow))


def test_torques_equal_rnea_with_fext_on_random_motions(model):
    """Free-flyer + spherical trial model: the one-pass and the closed-form torques equal RNEA
    with the wrenches as fext (the slow three-pass reference) on random configurations,
    velocities, accelerations and wrenches about random points; NaN rows stay NaN."""
    motion, feet = _random_case(model, 40, seed=1, nan_rows=(3, 17))
    _assert_same_torques(model, motion, feet)
    # the motion-only RNEA that run_ida passes is the IDA's own T̃ (inverse_dynamics)
    np.testing.assert_array_equal(joint_torques(model, motion, feet, motion_torques=inverse_dynamics(model, motion).tau_tilde),
                                  joint_torques(model, motion, feet))
    with pytest.raises(ValueError, match="motion_torques"):
        joint_torques(model, motion, feet, motion_torques=np.zeros((3, model.nv)))


def test_short_motions_take_the_fext_path_with_the_same_answer(model):
    """One to seven frames (a stream's single frame) go through fext in rnea even with
    closed_form: same torques."""
    for n in (1, 7):
        _assert_same_torques(model, *_random_case(model, n, seed=10 + n))


def _revolute_legs_model() -> pin.Model:
    """Free-flyer pelvis; right leg RX → RY → RZ, left leg spherical → RY → spherical, joint
    placements with rotations (so the placement product is exercised)."""
    m = pin.Model()
    root = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    rng = np.random.default_rng(7)

    def body(jid):
        m.appendBodyToJoint(jid, pin.Inertia(rng.uniform(1, 8), rng.normal(0, 0.1, 3), np.diag(rng.uniform(0.01, 0.1, 3))),
                            pin.SE3.Identity())

    body(root)
    for side, kinds in (("r", (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)),
                        ("l", (pin.JointModelSpherical, pin.JointModelRY, pin.JointModelSpherical))):
        parent = root
        for name, kind in zip(("hip", "knee", "ankle"), kinds):
            placement = pin.SE3(pin.exp3(rng.normal(0, 0.4, 3)), rng.normal(0, 0.3, 3))
            parent = m.addJoint(parent, kind(), placement, f"{name}_{side}")
            body(parent)
            m.addFrame(pin.Frame(f"J_{name}_{side}", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return m


def test_closed_form_torques_with_revolute_joints_and_rotated_placements():
    """One-axis revolute joints (closed form) and rotated joint placements."""
    m = _revolute_legs_model()
    _assert_same_torques(m, *_random_case(m, 30, seed=2, nan_rows=(0,)))


def test_other_joint_types_take_the_per_frame_path():
    """The 2D trial model's root is a composite (PX·PZ·RY) joint: the closed form falls back
    to one forwardKinematics + rnea with fext per frame; same answer as the reference."""
    from gaitlib.body.anthropometry import TRIAL_2D_RULES, bsp_2d_from_3d
    from gaitlib.body.model import build_trial_2d_model

    g = trial_geometry(1.72)
    m = build_trial_2d_model(bsp_2d_from_3d(bsp_trial(55.33, 1.72, geometry=g), rules=TRIAL_2D_RULES), geometry=g)
    _assert_same_torques(m, *_random_case(m, 20, seed=3, nan_rows=(5,)))


def test_torques_on_the_real_trial_equal_the_reference(trial_ida):
    """Every sharing method's foot wrenches and the raw plates on the real trial (1206
    frames): identical to the three-pass reference (closed form: to rounding)."""
    for feet in [*(s.feet for s in trial_ida.sharing.values()), trial_ida.plates]:
        _assert_same_torques(trial_ida.model, trial_ida.motion, feet)


def test_torques_refuse_wrenches_of_the_wrong_length(model):
    motion = _static(model)
    w = Wrench(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"foot_wrenches\['left'\].*\(3, 3\)"):
        joint_torques(model, motion, {"left": w})
    with pytest.raises(KeyError, match="unknown side 'middle'"):
        joint_torques(model, motion, {"middle": w})


def test_frame_and_foot_com_positions_equal_pinocchio_per_frame(model):
    """The array forward kinematics of frame_positions / foot_com_positions against
    Pinocchio's framesForwardKinematics and oMi·lever, frame by frame, on random configurations."""
    from gaitlib.kinetics.inverse_dynamics import ANKLE_FRAME, FOOT_JOINT, foot_com_positions, frame_positions

    q = _random_q(model, 15, np.random.default_rng(21))
    data = model.createData()
    for side in ("left", "right"):
        fid = model.getFrameId(ANKLE_FRAME[side])
        bodies = list(model.subtrees[model.getJointId(FOOT_JOINT[side])])
        masses = np.array([model.inertias[j].mass for j in bodies])
        ankle, com = frame_positions(model, q, ANKLE_FRAME[side]), foot_com_positions(model, q, side)
        for k, qk in enumerate(q):
            pin.framesForwardKinematics(model, data, qk)
            np.testing.assert_allclose(ankle[k], data.oMf[fid].translation, rtol=0, atol=1e-14)
            ref = masses @ np.array([data.oMi[j].act(model.inertias[j].lever) for j in bodies]) / masses.sum()
            np.testing.assert_allclose(com[k], ref, rtol=0, atol=1e-14)
