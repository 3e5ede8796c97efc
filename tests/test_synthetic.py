"""Synthetic trials of known answer through the whole `gaitlib ida` chain, per protocol."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.apps.cli import main
from gaitlib.io.trial import load_trial
from gaitlib.protocols.protocol import load_protocol
from gaitlib.studies.synthetic import GaitTiming, make_synthetic_trial, template_cloud

INNER = slice(5, -5)  # spline ends (50 ms) are not scored
ORIGIN_DEPTH_M = 0.04  # AMTI-like sensor origin below the surface (C3D ORIGIN z = -40 mm)


def _template(trial, protocol):
    r = load_protocol(protocol).resolve(trial.labels)
    return {lab: trial.marker(lab)[100] for lab in r.label_of.values()}


def _cli_moments(tmp_path, path, *extra):
    out = tmp_path / "out"
    assert main(["ida", str(path), "--out", str(out), *extra]) == 0
    csv = np.genfromtxt(out / "joint_moments.csv", delimiter=",", names=True)
    return csv, json.loads((out / "summary.json").read_text())


def _relative_errors(syn, csv):
    """max |ours − truth| / peak |truth| per joint over the inner frames."""
    out = {}
    for j in range(2, syn.model.njoints):
        name = syn.model.names[j]
        ours = np.column_stack([csv[f"{name}_moment_{ax}"] for ax in "xyz"])[INNER]
        truth = syn.joint_moment(name)[INNER]
        out[name] = float(np.nanmax(np.abs(ours - truth)) / np.nanmax(np.abs(truth)))
    return out


@pytest.fixture(scope="module")
def pig_template(fullbody_trial):
    proc = {k: v for k, v in fullbody_trial.subject.processing.items() if k not in ("Bodymass", "Height")}
    return _template(fullbody_trial, "pig_full"), proc


def test_timing_shares_hand_over_linearly():
    tm = GaitTiming(t0_s=0.1, stride_s=1.0, double_s=0.1)
    s = tm.shares(np.array([0.05, 0.1, 0.15, 0.2, 0.4, 0.6, 0.65, 0.7]))
    np.testing.assert_allclose(s["right"], [0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(s["right"] + s["left"], 1.0)
    assert [e[1:] for e in tm.events(0.75)] == [("right", "foot_strike"), ("left", "foot_off"),
                                                ("left", "foot_strike"), ("right", "foot_off")]


def test_pig_full_clean_recovers_known_torques(tmp_path, pig_template):
    """18 segments, 57 DOF, two plates: `gaitlib ida --filter none` (protocol detected,
    CFP with the plates) gives every joint torque within 1 % of that joint's peak."""
    tmpl, proc = pig_template
    syn = make_synthetic_trial(tmp_path / "pig.c3d", "pig_full", tmpl, mass_kg=85.8, height_m=1.735,
                               processing=proc, duration_s=1.4, origin_depth_m=ORIGIN_DEPTH_M)
    assert syn.projection_rounds > 1 and syn.projection_change < 1e-9  # the fixed point was reached
    csv, summary = _cli_moments(tmp_path, syn.path, "--filter", "none", "--sharing", "cfp")
    assert summary["protocol"] == "pig_full" and summary["sharing"] == "cfp" and summary["model"]["nv"] == 57
    assert summary["consistency_residual_rms_mm"] < 1e-3
    err = _relative_errors(syn, csv)
    assert len(err) == 17 and max(err.values()) < 0.01, err


def test_pig_full_noisy_within_stated_bound(tmp_path, pig_template):
    """1 mm marker noise, default SSA filter: joint-torque RMSE within 3 N·m at every joint
    (measured 0.5–2.2 N·m at the leg joints, < 0.6 N·m above the pelvis)."""
    tmpl, proc = pig_template
    syn = make_synthetic_trial(tmp_path / "pig.c3d", "pig_full", tmpl, mass_kg=85.8, height_m=1.735,
                               processing=proc, duration_s=1.4, noise_m=0.001, seed=4, origin_depth_m=ORIGIN_DEPTH_M)
    csv, _ = _cli_moments(tmp_path, syn.path, "--sharing", "cfp")
    for j in range(2, syn.model.njoints):
        name = syn.model.names[j]
        ours = np.column_stack([csv[f"{name}_moment_{ax}"] for ax in "xyz"])[INNER]
        rmse = np.sqrt(np.nanmean((ours - syn.joint_moment(name)[INNER]) ** 2))
        assert rmse < 3.0, (name, rmse)


def test_hbm2_clean_recovers_with_the_measured_model(tmp_path, trial):
    syn = make_synthetic_trial(tmp_path / "hbm2.c3d", "hbm2", _template(trial, "hbm2"), mass_kg=55.3, height_m=1.72,
                               duration_s=1.4, origin_depth_m=ORIGIN_DEPTH_M)
    assert syn.projection_rounds == 1  # HBM2's rules are rigid in each segment
    csv, summary = _cli_moments(tmp_path, syn.path, "--filter", "none", "--model", "measured", "--sharing", "cfp")
    assert summary["protocol"] == "hbm2" and summary["model"]["nv"] == 27
    err = _relative_errors(syn, csv)
    assert max(err.values()) < 0.01, err


def test_thesis37_runs_with_thesis_options_and_lab_axes(tmp_path, fullbody_trial):
    """The 37-marker set with the thesis's own BSP, no filter, lab axes. Table A.1 ties the
    knee, ankle and elbow centres to a parent marker and the child's axes, so a free 3D motion
    is not exactly representable (the chapter reports the error); here: the chain runs,
    the root residual vanishes (CFP) and the lab-axes moments are the distal ones rotated."""
    src = {lab: fullbody_trial.marker(lab)[100] for lab in fullbody_trial.labels}
    syn = make_synthetic_trial(tmp_path / "t37.c3d", "thesis37", template_cloud("thesis37", src), mass_kg=85.8,
                               height_m=1.735, duration_s=1.2, project=False, origin_depth_m=ORIGIN_DEPTH_M)
    args = ["--markerset", "thesis37", "--bsp", "thesis_table_3_4", "--filter", "none", "--sharing", "cfp"]
    lab, summary = _cli_moments(tmp_path / "a", syn.path, *args, "--frame", "lab")
    distal, _ = _cli_moments(tmp_path / "b", syn.path, *args)
    assert summary["protocol"] == "thesis37" and summary["model"] == {"nv": 57, "segments": 18}
    assert summary["residual_root_wrench_max"] < 1e-8
    # rotate the distal-axes knee moment into the lab with the shank orientation
    from gaitlib.kinetics.pipeline import run_ida

    res = run_ida(load_trial(syn.path), protocol="thesis37", bsp="thesis_table_3_4", filter="none", methods=("cfp",))
    data = res.model.createData()
    jid = res.model.getJointId("knee_r")
    k = 60
    pin.forwardKinematics(res.model, data, res.motion.q[k])
    m_distal = np.array([distal[f"knee_r_moment_{a}"][k] for a in "xyz"])
    m_lab = np.array([lab[f"knee_r_moment_{a}"][k] for a in "xyz"])
    np.testing.assert_allclose(m_lab, data.oMi[jid].rotation @ m_distal, rtol=1e-6, atol=1e-6)
