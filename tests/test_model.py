"""Tests of gaitlib.body.model against hand computations and Pinocchio's own algorithms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.body.anthropometry import (
    TRIAL_2D_RULES,
    SegmentBSP,
    UnknownSegmentError,
    bsp_2d_from_3d,
    bsp_thesis_3d,
    bsp_trial,
    thesis_geometry,
    thesis_table_3_5,
    trial_geometry,
)
from gaitlib.body.model import (
    JointType,
    ModelSpec,
    ModelSpecError,
    SegmentSpec,
    build_model,
    build_thesis_2d_model,
    build_thesis_3d_model,
    build_trial_2d_model,
    build_trial_model,
    configuration_from_absolute_angles,
    reference_configuration,
    thesis_3d_spec,
)
from gaitlib.core.rotations import angles_from_rotation, angular_velocity_map, rotation_from_angles

RNG = np.random.default_rng(20240611)


@pytest.fixture(scope="module")
def bsp3d():
    return bsp_thesis_3d()


@pytest.fixture(scope="module")
def model3d(bsp3d):
    return build_thesis_3d_model(bsp3d)


def _body_frames(model: pin.Model) -> list[int]:
    """BODY frame ids in joint order (one per segment)."""
    return [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]


def _random_angles(n: int) -> np.ndarray:
    a = RNG.uniform(-1.0, 1.0, size=(n, 3))
    a[:, 1] *= 0.8  # keep β away from the ±π/2 singularity of T
    return a


# --- counts and masses ------------------------------------------------------------------------


def test_thesis_3d_counts(model3d) -> None:
    assert model3d.nv == 57
    assert model3d.nq == 7 + 17 * 4
    # "18 bodies": 18 moving joints / BODY frames; Pinocchio's nbodies also counts the universe
    assert model3d.njoints - 1 == 18
    assert model3d.nbodies == 19
    assert sum(f.type == pin.FrameType.BODY for f in model3d.frames) == 18
    assert [model3d.joints[j].shortname() for j in range(1, 3)] == ["JointModelFreeFlyer", "JointModelSpherical"]
    assert sum(model3d.joints[j].shortname() == "JointModelSpherical" for j in range(1, 19)) == 17


def test_total_mass_equals_bsp_sum(model3d, bsp3d) -> None:
    assert pin.computeTotalMass(model3d) == pytest.approx(bsp3d.total_mass_kg, abs=1e-12)
    assert pin.computeTotalMass(model3d) == pytest.approx(85.0, abs=1e-12)


def _reference_positions(spec: ModelSpec) -> dict[str, np.ndarray]:
    """World position of every segment origin in the reference posture, root at the origin."""
    pos: dict[str, np.ndarray] = {}
    for s in spec.segments:
        pos[s.name] = (np.zeros(3) if s.parent is None else pos[s.parent]) + s.offset_in_parent_m
    return pos


def test_reference_posture_com_by_hand(bsp3d, model3d) -> None:
    spec = thesis_3d_spec(bsp3d)
    origins = _reference_positions(spec)
    total = sum(s.bsp.mass_kg for s in spec.segments)
    com = sum(s.bsp.mass_kg * (origins[s.name] + s.bsp.com_local_m) for s in spec.segments) / total
    data = model3d.createData()
    root = np.array([0.3, -0.2, 1.0])
    q = reference_configuration(model3d, root_position_m=root)
    np.testing.assert_allclose(pin.centerOfMass(model3d, data, q), com + root, atol=1e-12)
    # a few named points at the hand-summed positions
    pin.framesForwardKinematics(model3d, data, q)
    g = thesis_geometry()
    expected = {
        "J_hip_r": (g.hip_forward_m, -g.hip_half_width_m, -g.pelvis_drop_m),
        "J_knee_l": (g.hip_forward_m, g.hip_half_width_m, -g.pelvis_drop_m - 0.389),
        "J_cervical": (0.0, 0.0, g.torso_length_m),
        "E_head": (0.0, 0.0, g.torso_length_m + 0.142 + 0.103),
    }
    for name, p in expected.items():
        np.testing.assert_allclose(data.oMf[model3d.getFrameId(name)].translation, np.array(p) + root, atol=1e-12)
    # ankle (A15 = 0.087 m) and MTP (0.02 m) heights above the floor are consistent
    fz = {n: data.oMf[model3d.getFrameId(n)].translation[2] for n in ("J_ankle_r", "J_mtp_r")}
    assert fz["J_ankle_r"] - fz["J_mtp_r"] == pytest.approx(0.087 - 0.02, abs=1e-12)


def test_kinetic_energy_of_forefoot_by_hand(bsp3d, model3d) -> None:
    """Only the right MTP joint moves: KE = ½ m |ω × c|² + ½ ωᵀ I_G ω (reference posture)."""
    data = model3d.createData()
    q = reference_configuration(model3d)
    v = np.zeros(model3d.nv)
    jid = model3d.getJointId("mtp_r")
    omega = np.array([0.7, -1.3, 2.1])
    v[model3d.joints[jid].idx_v : model3d.joints[jid].idx_v + 3] = omega
    ff = bsp3d["forefoot_r"]
    v_g = np.cross(omega, ff.com_local_m)
    ke = 0.5 * ff.mass_kg * v_g @ v_g + 0.5 * omega @ np.diag(ff.inertia_principal_kgm2) @ omega
    assert pin.computeKineticEnergy(model3d, data, q, v) == pytest.approx(ke, rel=1e-12)
    # pure translation of the whole body: ½ M |u|²
    v[:] = 0.0
    v[:3] = [1.2, 0.1, -0.3]
    assert pin.computeKineticEnergy(model3d, data, q, v) == pytest.approx(0.5 * 85.0 * (1.44 + 0.01 + 0.09), rel=1e-12)


def test_trial_and_2d_model_counts() -> None:
    g = trial_geometry(1.720)
    bt = bsp_trial(55.33, 1.720, geometry=g)
    mt = build_trial_model(bt, geometry=g, markers={"M_RASIS": ("pelvis", (0.1, -0.12, -0.05))})
    assert mt.nv == 6 + 7 * 3 == 27 and mt.njoints - 1 == 8
    assert pin.computeTotalMass(mt) == pytest.approx(55.33, abs=1e-12)
    assert mt.frames[mt.getFrameId("M_RASIS")].type == pin.FrameType.OP_FRAME

    m2 = build_thesis_2d_model(bsp_2d_from_3d(bsp_thesis_3d()))
    assert m2.nv == 16 and m2.nq == 16 and m2.njoints - 1 == 14
    assert sum(m2.joints[j].shortname() == "JointModelRY" for j in range(1, 15)) == 13
    assert pin.computeTotalMass(m2) == pytest.approx(85.0, abs=1e-12)
    assert build_thesis_2d_model(thesis_table_3_5()).nv == 16

    mt2 = build_trial_2d_model(bsp_2d_from_3d(bt, rules=TRIAL_2D_RULES), geometry=g)
    assert mt2.nv == 9 and pin.computeTotalMass(mt2) == pytest.approx(55.33, abs=1e-12)


def test_2d_merge_conserves_whole_body_com() -> None:
    """3D model and its sagittal merge have the same whole-body COM (x, z) when they share geometry."""
    g = dataclasses.replace(thesis_geometry(), hip_forward_m=0.0, shoulder_drop_m=0.0)
    b3 = bsp_thesis_3d(geometry=g)
    b2 = bsp_2d_from_3d(b3, pelvis_drop_m=g.pelvis_drop_m, torso_length_m=g.torso_length_m)
    m3, m2 = build_thesis_3d_model(b3, geometry=g), build_thesis_2d_model(b2, geometry=g)
    c3 = pin.centerOfMass(m3, m3.createData(), reference_configuration(m3, root_position_m=(0, 0, g.pelvis_drop_m)))
    c2 = pin.centerOfMass(m2, m2.createData(), reference_configuration(m2))
    np.testing.assert_allclose(c2[[0, 2]], c3[[0, 2]], atol=1e-12)


# --- angles -----------------------------------------------------------------------------------


def test_rotation_angle_round_trip_and_pinocchio_rpy() -> None:
    angles = _random_angles(50)
    R = rotation_from_angles(angles[:, 0], angles[:, 1], angles[:, 2])
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
    np.testing.assert_allclose(angles_from_rotation(R), angles, atol=1e-12)
    for a, Ri in zip(angles[:5], R[:5]):  # Pinocchio's rpy is R = Rz(y) Ry(p) Rx(r) = Sγ Sβ Sα
        np.testing.assert_allclose(pin.rpy.rpyToMatrix(*a), Ri, atol=1e-14)
        np.testing.assert_allclose(pin.rpy.matrixToRpy(Ri), a, atol=1e-12)
    # elementary rotations of Eq. (3.19)
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_allclose(rotation_from_angles(0.3, 0, 0), [[1, 0, 0], [0, c, -s], [0, s, c]], atol=1e-15)
    np.testing.assert_allclose(rotation_from_angles(0, 0.3, 0), [[c, 0, s], [0, 1, 0], [-s, 0, c]], atol=1e-15)
    np.testing.assert_allclose(rotation_from_angles(0, 0, 0.3), [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-15)


def test_segment_orientations_in_pinocchio_equal_absolute_angles(model3d) -> None:
    angles = _random_angles(18)
    root = np.array([0.5, 0.1, 0.95])
    q = configuration_from_absolute_angles(model3d, root, angles)
    data = model3d.createData()
    pin.framesForwardKinematics(model3d, data, q)
    for k, fid in enumerate(_body_frames(model3d)):
        assert model3d.frames[fid].parentJoint == k + 1
        R = data.oMf[fid].rotation
        np.testing.assert_allclose(R, rotation_from_angles(*angles[k]), atol=1e-12, err_msg=model3d.frames[fid].name)
        np.testing.assert_allclose(angles_from_rotation(R), angles[k], atol=1e-10)
    np.testing.assert_allclose(data.oMf[model3d.getFrameId("J_lumbar")].translation, root, atol=1e-14)


def test_angular_velocity_map_against_pinocchio(model3d) -> None:
    """ω from pin.getFrameVelocity (LOCAL_WORLD_ALIGNED) = T(β, γ)·(α̇, β̇, γ̇), Eq. (3.93).

    Random smooth absolute-angle histories a(t) = a0 + a1 sin(w t + φ) for all 18 segments;
    v is the central difference of q(t) on the configuration manifold (``pin.difference``).
    """
    n = 18
    a0, a1 = _random_angles(n) * 0.6, RNG.uniform(-0.4, 0.4, (n, 3))
    w, phi = RNG.uniform(1.0, 6.0, (n, 3)), RNG.uniform(0, 2 * np.pi, (n, 3))

    def angles(t: float) -> np.ndarray:
        return a0 + a1 * np.sin(w * t + phi)

    def root(t: float) -> np.ndarray:
        return np.array([1.2 * t, 0.05 * np.sin(3 * t), 0.95 + 0.03 * np.cos(5 * t)])

    data = model3d.createData()
    h = 1e-6
    for t in (0.0, 0.37, 1.1):
        q0 = configuration_from_absolute_angles(model3d, root(t), angles(t))
        qm = configuration_from_absolute_angles(model3d, root(t - h), angles(t - h))
        qp = configuration_from_absolute_angles(model3d, root(t + h), angles(t + h))
        v = pin.difference(model3d, qm, qp) / (2 * h)
        pin.forwardKinematics(model3d, data, q0, v)
        pin.updateFramePlacements(model3d, data)
        rates = a1 * w * np.cos(w * t + phi)
        ang = angles(t)
        for k, fid in enumerate(_body_frames(model3d)):
            omega = pin.getFrameVelocity(model3d, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).angular
            np.testing.assert_allclose(omega, angular_velocity_map(*ang[k]) @ rates[k], atol=1e-7, err_msg=model3d.frames[fid].name)
        lin = pin.getFrameVelocity(model3d, data, model3d.getFrameId("J_lumbar"), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
        np.testing.assert_allclose(lin, (root(t + h) - root(t - h)) / (2 * h), atol=1e-7)


# --- statics ----------------------------------------------------------------------------------


def test_two_link_horizontal_leg_gravity_torques_by_hand() -> None:
    """Hip and knee torques holding a straight leg horizontal, against ``pin.rnea``.

    Free-body diagram (sagittal plane, X forward, Z up; leg rotated β_hip = −90° so that it
    points forward)::

        hip ●──────────●──────────────▶ X
            │  m1 g at d1│   m2 g at L1 + d2
            ▼          knee ▼

    Gravity's moment about +Y at the hip is +g (m1 d1 + m2 (L1 + d2)), so the joint torque
    needed (rnea with q̇ = q̈ = 0) is τ_hip = −g (m1 d1 + m2 (L1 + d2)); at the knee
    τ_knee = −g m2 d2; the root carries the weight, F_z = (m0 + m1 + m2) g.
    """
    m0, m1, m2, L1, d1, d2 = 10.0, 8.0, 3.5, 0.42, 0.18, 0.19
    root = SegmentBSP("pelvis", m0, 0.2, (0, 0, 0), (0.1, 0.1, 0.1))
    thigh = SegmentBSP("thigh", m1, L1, (0, 0, -d1), (0.1, 0.12, 0.02))
    shank = SegmentBSP("shank", m2, 0.43, (0, 0, -d2), (0.05, 0.05, 0.004))
    spec = ModelSpec(
        "two_link",
        (
            SegmentSpec("pelvis", None, JointType.PLANAR_XZ, "root", np.zeros(3), root),
            SegmentSpec("thigh", "pelvis", JointType.REVOLUTE_Y, "hip", np.zeros(3), thigh),
            SegmentSpec("shank", "thigh", JointType.REVOLUTE_Y, "knee", np.array([0, 0, -L1]), shank),
        ),
    )
    model = build_model(spec)
    g = 9.81
    q = np.array([0.0, 1.0, 0.0, -np.pi / 2, 0.0])
    tau = pin.rnea(model, model.createData(), q, np.zeros(5), np.zeros(5))
    assert tau[3] == pytest.approx(-g * (m1 * d1 + m2 * (L1 + d2)), rel=1e-12)
    assert tau[4] == pytest.approx(-g * m2 * d2, rel=1e-12)
    assert tau[1] == pytest.approx((m0 + m1 + m2) * g, rel=1e-12)
    assert tau[0] == pytest.approx(0.0, abs=1e-12)


# --- faults -----------------------------------------------------------------------------------


def test_spec_faults(bsp3d) -> None:
    b = bsp3d["pelvis"]
    root = SegmentSpec("pelvis", None, JointType.FREE_FLYER, "root", np.zeros(3), b)
    with pytest.raises(ModelSpecError, match="unknown or listed after"):
        ModelSpec("bad", (root, SegmentSpec("thigh", "ghost", JointType.SPHERICAL, "hip", np.zeros(3), b)))
    with pytest.raises(ModelSpecError, match="root"):
        ModelSpec("bad", (SegmentSpec("pelvis", None, JointType.SPHERICAL, "root", np.zeros(3), b),))
    with pytest.raises(ModelSpecError, match="duplicate segment"):
        ModelSpec("bad", (root, SegmentSpec("pelvis", "pelvis", JointType.SPHERICAL, "j", np.zeros(3), b)))
    with pytest.raises(ModelSpecError, match="NaN"):
        SegmentSpec("trunk", None, JointType.PLANAR_XZ, "root", np.zeros(3), thesis_table_3_5()["trunk"])
    with pytest.raises(UnknownSegmentError, match="tail"):
        thesis_3d_spec(bsp3d).with_points({"M_X": ("tail", (0, 0, 0))})
    m = build_thesis_3d_model(bsp3d)
    with pytest.raises(ModelSpecError, match="shape"):
        configuration_from_absolute_angles(m, np.zeros(3), np.zeros((17, 3)))


# --- the same sagittal model in natural coordinates --------------------------------------------


@pytest.mark.parametrize("which", ["thesis", "trial"])
def test_planar_equivalent_natural_ida_matches_rnea(which: str) -> None:
    """Natural-coordinates IDA on the library's own 2D models equals Pinocchio's RNEA."""
    from reference import SumOfSines

    from gaitlib.body import natural as nat
    from gaitlib.body.anthropometry import TRIAL_2D_RULES, bsp_2d_from_3d, bsp_thesis_3d, bsp_trial, trial_geometry
    from gaitlib.body.model import (
        build_thesis_2d_model,
        build_trial_2d_model,
        planar_equivalent,
        reference_configuration,
    )

    if which == "thesis":
        m = build_thesis_2d_model(bsp_2d_from_3d(bsp_thesis_3d()))
    else:
        g = trial_geometry(1.72)
        m = build_trial_2d_model(bsp_2d_from_3d(bsp_trial(55.33, 1.72, geometry=g), rules=TRIAL_2D_RULES), geometry=g)
    eq = planar_equivalent(m)
    assert eq.spec.n_segments == m.njoints - 1 and eq.spec.segments[0].name == "trunk"
    nm = nat.build_natural_model(eq.spec)
    assert nm.n_dof == m.nv
    assert nm.mass_matrix.trace() > 0 and sum(s.mass_kg for s in eq.spec.segments) == pytest.approx(
        pin.computeTotalMass(m))
    motion = SumOfSines.random(reference_configuration(m, root_position_m=(0, 0, 0.9)), np.full(m.nv, 0.3), seed=3)
    t = np.linspace(0.0, 0.5, 11)
    traj = nat.inverse_dynamics_trajectory(nm, lambda s: (eq.drivers(motion(s)[0]), *motion(s)[1:]), t)
    data = pin.Data(m)
    tau = np.array([pin.rnea(m, data, *motion(s)) for s in t])
    np.testing.assert_allclose(traj.generalized, tau, atol=1e-8 * np.abs(tau).max())


def test_planar_equivalent_rejects_3d_model() -> None:
    from gaitlib.body.anthropometry import bsp_thesis_3d
    from gaitlib.body.model import ModelSpecError, build_thesis_3d_model, planar_equivalent

    with pytest.raises(ModelSpecError, match="not a sagittal"):
        planar_equivalent(build_thesis_3d_model(bsp_thesis_3d()))


def test_formulation_agreement_and_kinetic_energy_helpers() -> None:
    from gaitlib.body.anthropometry import bsp_2d_from_3d, bsp_thesis_3d
    from gaitlib.body.model import (
        SmoothMotion,
        build_thesis_2d_model,
        element_kinetic_energies,
        formulation_agreement,
        reference_configuration,
    )

    b3 = bsp_thesis_3d()
    m = build_thesis_2d_model(bsp_2d_from_3d(b3))
    motion = SmoothMotion.random(reference_configuration(m, root_position_m=(0, 0, 0.9)), np.full(m.nv, 0.2), seed=0)
    q, v, a = motion(0.3)
    h = 1e-6  # derivatives are exact
    np.testing.assert_allclose((motion(0.3 + h)[0] - motion(0.3 - h)[0]) / (2 * h), v, atol=1e-6)
    np.testing.assert_allclose((motion(0.3 + h)[1] - motion(0.3 - h)[1]) / (2 * h), a, atol=1e-5)
    agree = formulation_agreement(m, motion, np.linspace(0, 0.2, 5))
    assert agree.natural.shape == (5, 16) and agree.names[3] == "cervical"
    assert agree.max_rel < 1e-9
    for name in ("thigh_r", "forefoot_l", "pelvis", "torso"):
        ke = element_kinetic_energies(b3[name], n_samples=20, seed=1)
        np.testing.assert_allclose(ke[:, 0], ke[:, 1], rtol=1e-10)
