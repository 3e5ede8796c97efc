"""Joint centres and axes from synthetic marker clouds (acceptance tests of the evaluator).

Each test builds a *known* posture — joint centres and segment rotations, including a random
whole-body rotation per frame — and places the markers by a forward construction: for every
segment, marker coordinates are chosen in the segment frame (origin at the proximal joint,
columns of ``R`` = u, v, w) so that the printed rule holds, then mapped to the lab,
``p = origin + R @ local``. The local coordinates below are derived by hand from the rule
definitions (Table A.1 for ``thesis37``), not from the evaluator. The evaluator must then give
back the joint centres and the rotation matrices to 1e-9.

A sketch of one such derivation, right shank (Table A.1)::

        J12 (origin) = M5 + A11 (0.423 u + 0.406 v - 0.198 w)   ->  M5 = -A11 (0.423, 0.406, -0.198)
        w = unit(M5 - M3)                                        ->  M3 = M5 - s e_z
        v = unit((M4 - M5) x (M3 - M5))                          ->  M4 = M5 + (x > 0, 0, z)
"""

from __future__ import annotations

import numpy as np
import pytest

from gaitlib.protocols.joint_centres import (
    DegenerateGeometryError,
    JointCentres,
    MissingMarkersError,
    MissingParametersError,
    RuleError,
    evaluate_rules,
    joint_centres,
    segment_lengths,
)
from gaitlib.protocols.markersets import load_markerset

N = 6  # frames
TOL = 1e-9


# ---------------------------------------------------------------------------- helpers
def rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) about unit axes (n, 3) by angles (n,)."""
    k = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    kx = np.zeros((len(k), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx -= kx.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def small_rotation(rng: np.random.Generator, max_angle: float = 0.6) -> np.ndarray:
    return rodrigues(rng.normal(size=(N, 3)), rng.uniform(0.05, max_angle, N))


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(N, 3, 3)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


def at(origin: np.ndarray, rot: np.ndarray, local) -> np.ndarray:
    """Lab position of segment-local coordinates: origin + R @ local."""
    return origin + np.einsum("nij,j->ni", rot, np.asarray(local, dtype=float))


def rx(phi: np.ndarray) -> np.ndarray:
    return rodrigues(np.tile([1.0, 0, 0], (N, 1)), phi)


def ry(theta: np.ndarray) -> np.ndarray:
    return rodrigues(np.tile([0, 1.0, 0], (N, 1)), theta)


class Truth:
    """Known joint centres, segment rotations and the markers placed from them."""

    def __init__(self) -> None:
        self.joints: dict[str, np.ndarray] = {}
        self.rot: dict[str, np.ndarray] = {}
        self.markers: dict[str, np.ndarray] = {}


def assert_recovered(jc: JointCentres, truth: Truth) -> None:
    assert set(truth.joints) == set(jc.markerset.joints)
    assert set(truth.rot) == set(jc.markerset.segments)
    for j, p in truth.joints.items():
        np.testing.assert_allclose(jc.joint(j), p, atol=TOL, rtol=0, err_msg=j)
    for s, r in truth.rot.items():
        np.testing.assert_allclose(jc.axes(s, orthonormalise=False), r, atol=TOL, rtol=0, err_msg=s)
        np.testing.assert_allclose(jc.axes(s), r, atol=TOL, rtol=0, err_msg=s)
        np.testing.assert_allclose(jc.origin(s), truth.joints[jc.markerset.segments[s].proximal], atol=TOL)


# ---------------------------------------------------------------------------- thesis37
THESIS_PARAMS = {"A2": 0.290, "A11": 0.099, "A12": 0.103, "A13": 0.275, "A14": 0.268,
                 "A15": 0.087, "A16": 0.091, "A17": 0.073, "A18": 0.069}

# per side: ids of (markers), (joints), (segments), (params), sign sg (+1 right, -1 left)
SIDES = {
    "R": dict(sg=+1.0, dt="M17", lhe="M18", fam="M19", rs="M20", mc5="M21", mc2="M22",
              gt="M6", lfe="M5", tt="M4", lmal="M3", cal="M2", mt5="M1", mt1="M34", hlx="M35",
              sh="J5", el="J8", wr="J9", hip="J2", kn="J12", an="J13", mtp="J14",
              A="RA", FA="RFA", H="RH", T="RT", S="RS", HF="RHF", FF="RFF",
              knee_d="A11", foot_l="A13", mal_h="A15", mal_d="A17"),
    "L": dict(sg=-1.0, dt="M24", lhe="M25", fam="M26", rs="M27", mc5="M28", mc2="M29",
              gt="M13", lfe="M12", tt="M11", lmal="M10", cal="M9", mt5="M8", mt1="M36", hlx="M37",
              sh="J6", el="J10", wr="J11", hip="J3", kn="J15", an="J16", mtp="J17",
              A="LA", FA="LFA", H="LH", T="LT", S="LS", HF="LHF", FF="LFF",
              knee_d="A12", foot_l="A14", mal_h="A16", mal_d="A18"),
}


def thesis_truth(seed: int = 1) -> Truth:
    rng = np.random.default_rng(seed)
    g = random_rotation(rng)                       # whole-body rotation, per frame
    t = Truth()
    jo, ro, mk, p = t.joints, t.rot, t.markers, THESIS_PARAMS

    def seg_rot(name: str) -> np.ndarray:
        ro[name] = g @ small_rotation(rng)
        return ro[name]

    jo["J1"] = rng.uniform(-2, 2, (N, 3)) + np.array([0.0, 0.0, 1.1])
    # pelvis: J1 = mid(J2, J3) - 0.01 u + 0.275 w;  J2/J3 = M15 + A2 (0.598, -/+0.344, -0.290)
    rp, a2 = seg_rot("P"), p["A2"]
    jo["J2"] = at(jo["J1"], rp, [0.01, -0.344 * a2, -0.275])
    jo["J3"] = at(jo["J1"], rp, [0.01, 0.344 * a2, -0.275])
    mk["M15"] = at(jo["J1"], rp, [0.01 - 0.598 * a2, 0.0, -0.275 + 0.290 * a2])
    mk["M7"] = at(mk["M15"], rp, [0.16, -0.12, 0.0])    # v: M14 - M7 along +y; w: ASIS level with M15
    mk["M14"] = at(mk["M15"], rp, [0.16, 0.13, 0.0])
    # torso: acromia at x = 0, same height; J5/J6 = M16/M23 -/+ 0.02 v - 0.05 w; M30 from J4
    rt = seg_rot("T")
    mk["M16"] = at(jo["J1"], rt, [0.0, -0.19, 0.42])
    mk["M23"] = at(jo["J1"], rt, [0.0, 0.18, 0.42])
    jo["J5"] = at(jo["J1"], rt, [0.0, -0.21, 0.37])
    jo["J6"] = at(jo["J1"], rt, [0.0, 0.20, 0.37])
    jo["J4"] = at(jo["J1"], rt, [-0.03, 0.004, 0.45])
    mk["M30"] = 2 * jo["J4"] - 0.5 * (jo["J5"] + jo["J6"])
    # neck: w = unit(J7 - J4); head: its v axis must lie in the neck y-z plane (u_N rule)
    rn = seg_rot("N")
    jo["J7"] = at(jo["J4"], rn, [0.0, 0.0, 0.11])
    rh = ro["H"] = rn @ rx(rng.uniform(-0.5, 0.5, N)) @ ry(rng.uniform(-0.5, 0.5, N))
    c = np.array([0.04, 0.0, 0.1])                  # J7 = mid(M31, M33) - 0.04 u - 0.1 w
    mk["M31"] = at(jo["J7"], rh, c + [0, -0.075, 0])
    mk["M33"] = at(jo["J7"], rh, c + [0, 0.075, 0])
    mk["M32"] = at(jo["J7"], rh, c + [0, 0.01, 0.09])

    for side, d in SIDES.items():
        sg = d["sg"]
        k = 1.0 if side == "R" else 1.07            # make the sides differ in size
        # arm: w = unit(J5 - J8) -> J8 on -z; u = (M17 - J5) x (J8 - J5) -> M17 at x = 0, lateral
        ra = seg_rot(d["A"])
        jo[d["el"]] = at(jo[d["sh"]], ra, [0, 0, -0.30 * k])
        mk[d["dt"]] = at(jo[d["sh"]], ra, [0, -sg * 0.04, -0.12])
        # forearm: J8 = M18 + 0.0455 u +/- 0.035 v; w = unit(M18 - M20); M19 anterior (x > 0)
        rf = seg_rot(d["FA"])
        m18 = [-0.0455, -sg * 0.035, 0.0]
        mk[d["lhe"]] = at(jo[d["el"]], rf, m18)
        mk[d["rs"]] = at(jo[d["el"]], rf, np.add(m18, [0, 0, -0.24 * k]))
        mk[d["fam"]] = at(jo[d["el"]], rf, np.add(m18, [0.03, 0, -0.12]))
        # hand: J9 = M20 + 0.025 u +/- 0.015 v; u = unit(M22 - M21); M20 - M21 = (p, 0, q > 0)
        rw = seg_rot(d["H"])
        jo[d["wr"]] = at(mk[d["rs"]], rw, [0.025, sg * 0.015, 0.0])
        mk[d["mc5"]] = at(mk[d["rs"]], rw, [0.02, 0.0, -0.08])
        mk[d["mc2"]] = at(mk[d["mc5"]], rw, [0.05 * k, 0.0, 0.0])
        # thigh: w = unit(J2 - J12); u = (M6 - J2) x (J12 - J2) (right), mirrored order (left)
        rT = seg_rot(d["T"])
        jo[d["kn"]] = at(jo[d["hip"]], rT, [0, 0, -0.41 * k])
        mk[d["gt"]] = at(jo[d["hip"]], rT, [0, -sg * 0.07, -0.05])
        # shank: J12 = M5 + A (0.423 u +/- 0.406 v - 0.198 w); M3 below M5; M4 anterior
        rs, kd = seg_rot(d["S"]), p[d["knee_d"]]
        m5 = -kd * np.array([0.423, sg * 0.406, -0.198])
        mk[d["lfe"]] = at(jo[d["kn"]], rs, m5)
        mk[d["lmal"]] = at(jo[d["kn"]], rs, m5 + [0, 0, -0.40 * k])
        mk[d["tt"]] = at(jo[d["kn"]], rs, m5 + [0.05, 0, -0.07])
        # hindfoot: J13 = M3 - 0.008 A13 u + 0.393 A15 v + 0.706 A17 w, mirrored for J16
        # (sign on v flips); u = unit(M1 - M2); w = (M1 - M3) x (M2 - M3) on the right and
        # (M9 - M10) x (M8 - M10) on the left -> M1, M2 in the plane z = z(M3), mirrored
        rhf = seg_rot(d["HF"])
        m3 = np.array([0.008 * p[d["foot_l"]], -sg * 0.393 * p[d["mal_h"]], -0.706 * p[d["mal_d"]]])
        jo[d["an"]] = at(mk[d["lmal"]], rhf, -m3)
        mk[d["cal"]] = at(mk[d["lmal"]], rhf, [-0.06, sg * 0.03, 0.0])
        mk[d["mt5"]] = at(mk[d["cal"]], rhf, [0.19 * k, 0.0, 0.0])
        # forefoot: v = unit(M34 - M1) (right) / unit(M8 - M36) (left);
        # J14 = 0.95 M34 + 0.05 M1 - 0.015 w; M35 forward of M1 in the plane z = 0
        rff = seg_rot(d["FF"])
        dm = 0.07 * k
        mk[d["mt1"]] = at(mk[d["mt5"]], rff, [0, sg * dm, 0])
        jo[d["mtp"]] = at(mk[d["mt5"]], rff, [0, sg * 0.95 * dm, -0.015])
        mk[d["hlx"]] = at(mk[d["mt5"]], rff, [0.06, sg * 0.05, 0.0])
    return t


def test_thesis37_recovers_known_posture() -> None:
    truth = thesis_truth()
    ms = load_markerset("thesis37")
    assert set(truth.markers) == set(ms.markers)
    jc = joint_centres(ms, truth.markers, params=THESIS_PARAMS)
    assert jc.n_frames == N
    assert_recovered(jc, truth)


def test_thesis37_accepts_labels_and_second_posture() -> None:
    truth = thesis_truth(seed=7)
    ms = load_markerset("thesis37")
    by_label = {ms.markers[m].label: v for m, v in truth.markers.items()}
    jc = joint_centres("thesis37", by_label, params=THESIS_PARAMS)
    assert_recovered(jc, truth)
    np.testing.assert_allclose(jc.joint("RKJC"), truth.joints["J12"], atol=TOL)


def test_axes_are_rotations() -> None:
    jc = joint_centres("thesis37", thesis_truth(3).markers, params=THESIS_PARAMS)
    for s in jc.markerset.segments:
        r = jc.axes(s)
        np.testing.assert_allclose(r.transpose(0, 2, 1) @ r, np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


# ---------------------------------------------------------------------------- hbm2
def harrington_local(pw: float, pd: float, side: str) -> np.ndarray:
    """Hand computation: HJC in the (forward, left, up) pelvis frame at mid-ASIS, metres."""
    lateral = 0.33 * pw + 0.0073                       # Harrington (2007), 7.3 mm
    return np.array([-0.24 * pd - 0.0099, (-lateral if side == "R" else lateral), -0.30 * pw - 0.0109])


def hbm2_truth(seed: int = 2, *, pw: float = 0.26, p_depth: float = 0.15) -> tuple[Truth, dict]:
    rng = np.random.default_rng(seed)
    g = random_rotation(rng)
    t = Truth()
    jo, ro, mk = t.joints, t.rot, t.markers

    def seg_rot(name: str) -> np.ndarray:
        ro[name] = g @ small_rotation(rng)
        return ro[name]

    # pelvis in its own frame (origin mid-ASIS): ASIS on the y axis, PSIS behind, same plane
    o = rng.uniform(-2, 2, (N, 3)) + [0.0, 0.0, 1.0]
    rp = seg_rot("P")
    b1, b2 = 0.05, 0.04                               # asymmetric PSIS: mid-PSIS off the mid-plane
    loc = {"LASIS": [0, pw / 2, 0], "RASIS": [0, -pw / 2, 0],
           "LPSIS": [-p_depth, b1, 0], "RPSIS": [-p_depth, -b2, 0]}
    for m, v in loc.items():
        mk[m] = at(o, rp, v)
    pd = float(np.hypot(p_depth, (b1 - b2) / 2))
    hjc = {s: harrington_local(pw, pd, s) for s in "RL"}
    jo["J2"], jo["J3"] = at(o, rp, hjc["R"]), at(o, rp, hjc["L"])
    j1_local = 0.5 * (hjc["R"] + hjc["L"]) + [-0.01, 0.0, 0.275]   # Table A.1 offsets
    jo["J1"] = at(o, rp, j1_local)
    # trunk: origin J1; C7/JN in the x-z plane around B = mid(T10, XIPH); w = unit(mid(C7, JN) - B)
    rt = seg_rot("T")
    b = np.array([0.02, 0.0, 0.22])
    mk["C7"] = at(jo["J1"], rt, b + [-0.09, 0, 0.31])
    mk["JN"] = at(jo["J1"], rt, b + [0.09, 0, 0.23])
    mk["T10"] = at(jo["J1"], rt, b + [-0.1, 0.01, -0.02])
    mk["XIPH"] = at(jo["J1"], rt, b - [-0.1, 0.01, -0.02])
    jo["J4"] = at(jo["J1"], rt, b + [0, 0, 0.27])
    lengths = {"P:J2-J3": 2 * (0.33 * pw + 0.0073), "T": float(np.linalg.norm(b + [0, 0, 0.27]))}

    for side, sg, hip, kn, an, mtp, T, S, F in (("R", 1.0, "J2", "J12", "J13", "J14", "RT", "RS", "RHF"),
                                                ("L", -1.0, "J3", "J15", "J16", "J17", "LT", "LS", "LHF")):
        k = 1.0 if side == "R" else 0.96
        # thigh: epicondyles at x = 0 symmetric about the knee; u = normal of (hip, LEK, MEK)
        rT, lt = seg_rot(T), 0.40 * k
        jo[kn] = at(jo[hip], rT, [0, 0, -lt])
        mk[f"{side}LEK"] = at(jo[hip], rT, [0, -sg * 0.05, -lt + 0.01])
        mk[f"{side}MEK"] = at(jo[hip], rT, [0, sg * 0.05, -lt - 0.01])
        mk[f"{side}LTHI"] = at(jo[hip], rT, [0.02, -sg * 0.08, -0.2])
        # shank: malleoli at x = 0 symmetric about the ankle
        rs, ls = seg_rot(S), 0.42 * k
        jo[an] = at(jo[kn], rs, [0, 0, -ls])
        mk[f"{side}LM"] = at(jo[kn], rs, [0, -sg * 0.035, -ls - 0.012])
        mk[f"{side}MM"] = at(jo[kn], rs, [0, sg * 0.035, -ls + 0.012])
        mk[f"{side}LSHA"] = at(jo[kn], rs, [0.01, -sg * 0.06, -0.2])
        # foot: MT2/MT5 symmetric about the forefoot point, heel behind it, all at one height
        rf = seg_rot(F)
        j14 = np.array([0.14, sg * 0.01, -0.05]) * k
        jo[mtp] = at(jo[an], rf, j14)
        mk[f"{side}HEE"] = at(jo[mtp], rf, [-0.20 * k, 0, 0])
        mk[f"{side}MT2"] = at(jo[mtp], rf, [0.01, sg * 0.025, 0])
        mk[f"{side}MT5"] = at(jo[mtp], rf, [-0.01, -sg * 0.025, 0])
        lengths[T], lengths[S], lengths[F] = lt, ls, float(np.linalg.norm(j14))
    return t, lengths


def test_hbm2_recovers_known_posture() -> None:
    truth, _ = hbm2_truth()
    ms = load_markerset("hbm2")
    assert set(truth.markers) == set(ms.markers)
    assert_recovered(joint_centres(ms, truth.markers), truth)


def test_harrington_hand_computation_in_pelvis_frame() -> None:
    """PW = 0.26 m, PD = 0.15 m (symmetric PSIS): RHJC = (-45.9, -93.1, -88.9) mm at mid-ASIS."""
    ms = load_markerset("hbm2")
    pw, pd = 0.26, 0.15
    rng = np.random.default_rng(5)
    r, o = random_rotation(rng), rng.normal(size=(N, 3))
    loc = {"LASIS": [0, pw / 2, 0], "RASIS": [0, -pw / 2, 0], "LPSIS": [-pd, 0.045, 0], "RPSIS": [-pd, -0.045, 0]}
    out = evaluate_rules(ms, {m: at(o, r, v) for m, v in loc.items()}, outputs=["J2", "J3", "PW", "PD"])
    np.testing.assert_allclose(out["PW"], pw, atol=1e-12)
    np.testing.assert_allclose(out["PD"], pd, atol=1e-12)
    # by hand, mm: x = -0.24*150 - 9.9 = -45.9; y = -(0.33*260 + 7.3) = -93.1; z = -0.30*260 - 10.9 = -88.9
    rhjc = np.array([-45.9, -93.1, -88.9]) / 1000
    lhjc = rhjc * [1, -1, 1]
    back = lambda p: np.einsum("nji,nj->ni", r, p - o)  # lab -> pelvis frame  # noqa: E731
    np.testing.assert_allclose(back(out["J2"]), np.broadcast_to(rhjc, (N, 3)), atol=1e-12)
    np.testing.assert_allclose(back(out["J3"]), np.broadcast_to(lhjc, (N, 3)), atol=1e-12)


def test_segment_lengths_match_truth_and_vary_with_noise() -> None:
    truth, lengths = hbm2_truth(seed=4)
    jc = joint_centres("hbm2", truth.markers)
    got = segment_lengths(jc)
    assert set(got) == {"P:J1-J2", "P:J1-J3", "P:J2-J3", "T", "RT", "RS", "RHF", "LT", "LS", "LHF"}
    for key, value in lengths.items():
        np.testing.assert_allclose(got[key], value, atol=TOL, err_msg=key)
    rng = np.random.default_rng(0)
    noisy = {m: v + rng.normal(scale=0.005, size=v.shape) for m, v in truth.markers.items()}
    assert np.ptp(joint_centres("hbm2", noisy).segment_lengths()["RS"]) > 1e-4


def test_params_override_defaults() -> None:
    truth, _ = hbm2_truth()
    ms = load_markerset("hbm2")
    base = joint_centres(ms, truth.markers)
    moved = joint_centres(ms, truth.markers, params={"lumbar_dz": 0.30})
    np.testing.assert_allclose(moved.joint("J1") - base.joint("J1"), 0.025 * base.values["w_P"], atol=TOL)


def test_nan_frames_propagate_without_warnings() -> None:
    truth, _ = hbm2_truth()
    mk = dict(truth.markers)
    mk["RMT5"] = mk["RMT5"].copy()
    mk["RMT5"][2] = np.nan
    jc = joint_centres("hbm2", mk)
    assert np.isnan(jc.joint("J14")[2]).all() and np.isfinite(jc.joint("J14")[[0, 1, 3]]).all()
    r = jc.axes("RHF")
    assert np.isnan(r[2]).all() and np.isfinite(r[3]).all()


# ---------------------------------------------------------------------------- faults
def test_missing_markers_are_all_listed() -> None:
    truth = thesis_truth()
    mk = {m: v for m, v in truth.markers.items() if m not in {"M3", "M22", "M35"}}
    with pytest.raises(MissingMarkersError) as err:
        joint_centres("thesis37", mk, params=THESIS_PARAMS)
    assert err.value.missing == ("M3", "M22", "M35")
    assert "RLMAL" in str(err.value) and "3 marker(s)" in str(err.value)


def test_only_needed_markers_are_required() -> None:
    truth, _ = hbm2_truth()
    pelvis = {m: truth.markers[m] for m in ("LASIS", "RASIS", "LPSIS", "RPSIS")}
    out = evaluate_rules(load_markerset("hbm2"), pelvis, outputs=["J1"])
    np.testing.assert_allclose(out["J1"], truth.joints["J1"], atol=TOL)


def test_missing_parameters_are_all_listed() -> None:
    with pytest.raises(MissingParametersError) as err:
        joint_centres("thesis37", thesis_truth().markers, params={"A2": 0.29})
    assert err.value.missing == ("A11", "A12", "A13", "A14", "A15", "A16", "A17", "A18")


def test_bad_marker_shape_named() -> None:
    truth, _ = hbm2_truth()
    mk = dict(truth.markers, RHEE=np.zeros(3))
    with pytest.raises(ValueError, match="RHEE"):
        joint_centres("hbm2", mk)


def test_degenerate_geometry_named() -> None:
    truth, _ = hbm2_truth()
    mk = dict(truth.markers, LASIS=truth.markers["RASIS"])
    with pytest.raises(DegenerateGeometryError, match="v_P"):
        joint_centres("hbm2", mk)


A, B = np.zeros((2, 3)), np.ones((2, 3))


@pytest.mark.parametrize(
    "rules, match",
    [
        ({"K": "mid(A, Q)"}, r"rule 'K'.*undefined symbol\(s\) Q"),
        ({"K": "A * B"}, r"rule 'K'.*vector \* vector"),
        ({"K": "A + 1.0"}, r"rule 'K'.*add/subtract a vector and a scalar"),
        ({"K": "unit(2.0)"}, r"rule 'K'.*unit\(\) needs vector"),
        ({"K": "1.0 / A"}, r"rule 'K'.*divide by a vector"),
        ({"K": "L + A", "L": "K - B"}, r"cycle"),
        ({"K": "__import__('os')"}, r"rule 'K'.*unknown function"),
        ({"K": "A.real"}, r"rule 'K'.*Attribute is not allowed"),
        ({"K": "A ** 2"}, r"rule 'K'.*not allowed"),
        ({"K": "cross(A)"}, r"rule 'K'.*cross\(\) takes 2"),
        ({"K": "mid(A,"}, r"rule 'K'.*syntax error"),
    ],
)
def test_bad_rules_are_named(rules: dict[str, str], match: str) -> None:
    with pytest.raises(RuleError, match=match):
        evaluate_rules(rules, {"A": A, "B": B})


def test_left_handed_rules_rejected_by_axes() -> None:
    truth, _ = hbm2_truth()
    ms = load_markerset("hbm2")
    values = dict(joint_centres(ms, truth.markers).values)
    values["v_P"] = -values["v_P"]
    with pytest.raises(RuleError, match="right-handed"):
        JointCentres(ms, values).axes("P")


def test_nearest_rotation_equals_the_svd_polar_factor():
    """Newton's polar iteration (nearly orthonormal triads) and the SVD branch (others) both
    give U Vᵀ of the SVD, on seeded random rotations perturbed by 1e-9 and by 1e-2."""
    import pinocchio as pin

    from gaitlib.protocols.joint_centres import nearest_rotation

    rng = np.random.default_rng(31)
    R = np.array([pin.exp3(w) for w in rng.normal(size=(200, 3))])
    for size in (1e-9, 1e-2):
        m = R + rng.normal(scale=size, size=R.shape)
        u, _, vt = np.linalg.svd(m)
        out = nearest_rotation(m)
        np.testing.assert_allclose(out, u @ vt, rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(out), 1.0, atol=1e-14)
