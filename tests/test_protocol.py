"""Protocols as data: detection, aliases, fallbacks, parameters, the generic subject model,
and the rule that no marker label appears in library code."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.body import subject as C_subject
from gaitlib.motion import markers as C_markers, consistency as C
from gaitlib.protocols.joint_centres import MissingParametersError
from gaitlib.protocols.markersets import available_markersets, load_markerset
from gaitlib.protocols.protocol import (
    ProtocolError,
    UnknownProtocolError,
    available_protocols,
    detect_protocol,
    load_protocol,
)
from gaitlib.body.subject import BSPError, bsp_for_protocol, protocol_parameters

LIB = Path(__file__).resolve().parents[1] / "gaitlib"


def test_shipped_protocols_and_topologies():
    assert available_protocols() == ("hbm2", "pig_full", "pig_lower", "thesis37")
    for name, n in (("hbm2", 8), ("pig_lower", 8), ("pig_full", 18), ("thesis37", 18)):
        p = load_protocol(name)
        assert p.n_segments == n, name
        assert p.bodies[0].parent is None and all(b.parent for b in p.bodies[1:])
        # parents come before children, and every body's joint name is unique
        seen = set()
        for b in p.bodies:
            assert b.parent is None or b.parent in seen
            seen.add(b.segment)
        assert len({b.joint for b in p.bodies}) == n


def test_no_marker_label_in_library_code():
    """Every label and alias of every shipped set, quoted in a .py file of gaitlib, is a
    protocol-specific assumption in code: there must be none. An alias that is the marker's
    own id (thesis37 accepts its ids M1…M37 as labels) is a rule symbol, not a label: ids are
    what code and docstrings may name (``"M3"``), and the thesis's joint torques M1–M6 share
    those names; such an alias is checked only where it is also the marker's label (the
    Plug-in-Gait sets, whose ids are their labels, stay checked)."""
    labels = set()
    for name in available_markersets():
        for m in load_markerset(name).markers.values():
            labels |= {n for n in m.names if n != m.id or n == m.label}
    hits = []
    for path in LIB.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        for lab in labels:
            if re.search(rf"[\"']{re.escape(lab)}[\"']", text):
                hits.append(f"{path.relative_to(LIB)}: {lab}")
    assert not hits, hits


def test_detection_picks_the_richest_fitting_protocol(trial, fullbody_trial):
    assert detect_protocol(trial.labels).protocol.name == "hbm2"
    r = detect_protocol(fullbody_trial.labels)
    assert r.protocol.name == "pig_full" and r.ok
    lower = [lab for lab in fullbody_trial.labels if lab[1:] in ("ASI", "PSI", "THI", "KNE", "TIB", "ANK", "TOE", "HEE")]
    assert detect_protocol(lower).protocol.name == "pig_lower"


def test_detection_failure_lists_what_each_protocol_misses():
    with pytest.raises(UnknownProtocolError) as err:
        detect_protocol(["LASI", "RASI", "FOO"], path="x.c3d")
    msg = str(err.value)
    assert "x.c3d" in msg and "pig_lower: missing" in msg and "LKNE" in msg and "hbm2: missing" in msg


def test_aliases_resolve_hbm2_style_names_for_plug_in_gait():
    p = load_protocol("pig_lower")
    r = p.resolve(["LASIS", "RASIS", "SACR", "LTHI", "LLEK", "LTIB", "LLM", "LTOE", "LHEE",
                   "RTHI", "RKNE", "RTIB", "RANK", "RTOE", "RHEE"])
    assert r.ok and r.label_of["LASI"] == "LASIS" and r.label_of["LKNE"] == "LLEK"
    # PSIS absent: the mid-PSIS point falls back to the sacrum, the knee to the chord rule
    assert r.markerset.rules["PSIS_mid"] == "SACR"
    assert "sqrt" in r.markerset.rules["J15"] and r.markerset.rules["J15"] != p.markerset.rules["J15"]
    lf = p.lab_frame_labels(r.label_of)
    assert lf["posterior"] == ["SACR"] and lf["anterior"] == ["LASIS", "RASIS"]


def test_chord_knee_is_half_width_medial_with_a_right_angle():
    """Closed-form chord rule: |KJC − KNE| = width/2 + marker radius and the angle
    HJC–KJC–KNE is 90°, in the plane of HJC, THI and KNE (Plug-in-Gait's definition)."""
    ms = load_protocol("pig_lower").markerset.for_markers([])
    rng = np.random.default_rng(3)
    hip = np.array([[0.0, 0.0, 0.9]])
    kne = hip + np.array([[0.02, -0.06, -0.42]]) + rng.normal(0, 0.01, (1, 3))
    thi = 0.5 * (hip + kne) + np.array([[0.03, -0.08, 0.0]])
    from gaitlib.protocols.joint_centres import evaluate_rules

    rules = {k: ms.rules[k] for k in ("RK_d", "RK_e1", "RK_a", "RK_p")}
    rules["K"] = ms.rules["J12"]
    out = evaluate_rules(rules, {"J2": hip, "RKNE": kne, "RTHI": thi},
                         params={"knee_width_r": 0.10, "marker_radius": 0.007})
    k = out["K"][0]
    assert np.linalg.norm(k - kne[0]) == pytest.approx(0.057, abs=1e-12)
    assert np.dot(hip[0] - k, kne[0] - k) == pytest.approx(0.0, abs=1e-12)
    n = np.cross(thi[0] - kne[0], hip[0] - kne[0])
    assert np.dot(k - kne[0], n) == pytest.approx(0.0, abs=1e-12)
    assert k[1] > kne[0, 1]  # medial of the lateral marker for the right leg (+Y is left)


def test_parameters_from_processing_options_defaults_and_estimates(fullbody_trial):
    r = detect_protocol(fullbody_trial.labels)
    proc = fullbody_trial.subject.processing
    vals, src = protocol_parameters(r, proc, height_m=1.735, mass_kg=85.8, overrides={"knee_width_r": 0.2})
    assert vals["leg_length_r"] == pytest.approx(0.875) and src["leg_length_r"] == "PROCESSING:RLegLength"
    assert vals["knee_width_r"] == 0.2 and src["knee_width_r"] == "option"
    assert src["marker_radius"] == "default"
    no_troch = {k: v for k, v in proc.items() if "Trocanter" not in k}
    vals, src = protocol_parameters(r, no_troch, height_m=1.735, mass_kg=85.8)
    assert src["asis_troch_r"] == "estimate"
    assert vals["asis_troch_r"] == pytest.approx(0.1288 * 0.875 - 0.04856)  # Davis et al. (1991)
    with pytest.raises(MissingParametersError, match="RLegLength"):
        protocol_parameters(r, {}, height_m=1.735, mass_kg=85.8)


def test_generic_model_reproduces_measured_offsets(fullbody_trial):
    """The subject model's joint offsets are the medians of the marker-derived ones: at a
    frame where the rules are exactly rigid the model frames put the knee where the rules do."""
    targets, centres = C_markers.joint_targets(fullbody_trial, filter="none")
    sub = C_subject.fit_subject_model(fullbody_trial, targets, centres)
    m = sub.model
    assert (m.nv, m.njoints - 1) == (57, 18)
    assert pin.computeTotalMass(m) == pytest.approx(85.8, rel=1e-6)
    for parent, joint, child in (("RHF", "mtp_r", "J14"), ("P", "hip_l", "J3"), ("RT", "knee_r", "J12")):
        R, o = targets.axes[parent], targets.points[load_protocol("pig_full").body(parent).origin]
        local = np.einsum("nji,nj->ni", R, targets.points[child] - o)
        off = m.jointPlacements[m.getJointId(joint)].translation
        np.testing.assert_allclose(off, np.nanmedian(local, axis=0), atol=1e-12, err_msg=joint)
    # the subject's own MTP sits forward of and below the ankle in the hindfoot frame (no template)
    mtp = m.jointPlacements[m.getJointId("mtp_r")].translation
    assert mtp[0] > 0.1 and mtp[2] < -0.02


def test_bsp_sources_and_file_validation(tmp_path, fullbody_trial):
    p = load_protocol("pig_full")
    targets, centres = C_markers.joint_targets(fullbody_trial, filter="none")
    sub = C_subject.fit_subject_model(fullbody_trial, targets, centres, bsp="thesis_table_3_4")
    assert pin.computeTotalMass(sub.model) == pytest.approx(73.999, abs=1e-3)  # as printed
    with pytest.raises(BSPError, match="thesis Table 3.4 has no segment for hat"):
        C_subject.fit_subject_model(fullbody_trial, targets, centres, protocol="pig_lower", bsp="thesis_table_3_4")
    bad = tmp_path / "bsp.toml"
    bad.write_text("[segments.pelvis]\nmass_kg = 10\ncom_m = [0, 0]\ninertia_kgm2 = [1, 1, 1]\n")
    with pytest.raises(BSPError, match="no \\[segments.<body>\\] for torso"):
        bsp_for_protocol(p, None, bad, mass_kg=80.0)  # type: ignore[arg-type]
    lines = []
    for b in p.bodies:
        lines.append(f"[segments.{b.name}]\nmass_kg = 2.0\ncom_m = [0, 0, -0.1]\ninertia_kgm2 = [0.01, 0.01, 0.002]\n")
    lines[3] = lines[3].replace("com_m = [0, 0, -0.1]", "com_m = [0, 0]")
    bad.write_text("\n".join(lines))
    with pytest.raises(BSPError, match=r"\[segments.head\] com_m must be 3 numbers"):
        bsp_for_protocol(p, None, bad, mass_kg=80.0)  # type: ignore[arg-type]


def test_gappy_and_unlabelled_markers_do_not_block(fullbody_trial):
    """testsample.c3d: C7 is missing for the last 17 frames, unlabelled *117/*118 are
    mostly empty. The trial loads, the thorax is held (not invented) there, the rest is solved."""
    assert not any(lab.startswith("*") for lab in fullbody_trial.labels)
    assert fullbody_trial.unfilled_gaps["C7"] == [(187, 203)]
    targets, centres = C_markers.joint_targets(fullbody_trial, filter="ssa")
    assert np.isnan(targets.axes["T"][190:]).all() and np.isfinite(targets.axes["T"][:187]).all()
    sub = C_subject.fit_subject_model(fullbody_trial, targets, centres)
    res = C.solve_consistency(sub.model, targets, sub.targets)
    assert res.undetermined["torso"][187:].all() and not res.undetermined["torso"][:187].any()
    assert res.converged.all() and np.nanmedian(res.residual_rms_m) < 0.005


def test_lab_frame_from_sacrum_alone(tmp_path):
    from conftest import write_synthetic_c3d

    from gaitlib.io.trial import load_trial

    # walking along C3D −Y, Z up: forward = −Y, left = +X
    markers = {name: np.tile(np.array(xyz, float), (5, 1)) for name, xyz in
               {"LASI": (120, -100, 1000), "RASI": (-120, -100, 1000), "SACR": (0, 60, 1010)}.items()}
    t = load_trial(write_synthetic_c3d(tmp_path / "sacr.c3d", markers_mm=markers), protocol="pig_lower")
    np.testing.assert_array_equal(t.lab_from_c3d, [[0, -1, 0], [1, 0, 0], [0, 0, 1]])


def test_unknown_protocol_and_builder():
    with pytest.raises(ProtocolError, match="no protocol 'nope'"):
        load_protocol("nope")
    with pytest.raises(ProtocolError, match="unknown model builder"):
        load_protocol("hbm2").with_builder("template")


def test_vaughan_bsp_legs_from_the_regressions(fullbody_trial):
    """--bsp vaughan: leg masses are Vaughan et al. (1992) evaluated on the given Table 3.2
    measurements and the measured lengths; the rest shares the remaining mass."""
    from gaitlib.body.anthropometry import Measurement, Subject, vaughan_lower_limb

    targets, centres = C_markers.joint_targets(fullbody_trial, filter="none")
    with pytest.raises(BSPError, match="A5, A6, A9, A10"):
        C_subject.fit_subject_model(fullbody_trial, targets, centres, bsp="vaughan")
    meas = {"A5": 0.52, "A6": 0.51, "A9": 0.38, "A10": 0.37, "A15": 0.08, "A16": 0.08, "A17": 0.07,
            "A18": 0.07, "A19": 0.10, "A20": 0.10}
    sub = C_subject.fit_subject_model(fullbody_trial, targets, centres, bsp="vaughan", measurements=meas)
    assert sub.bsp.total_mass_kg == pytest.approx(fullbody_trial.subject.mass_kg, rel=1e-12)
    lengths = sub.side_lengths_m
    vals = {"A1": fullbody_trial.subject.mass_kg, **meas, "A3": lengths["thigh_r"], "A4": lengths["thigh_l"], "A7": lengths["shank_r"],
            "A8": lengths["shank_l"], "A13": lengths["hindfoot_r"] + lengths["forefoot_r"],
            "A14": lengths["hindfoot_l"] + lengths["forefoot_l"]}
    ref = vaughan_lower_limb(Subject("s", 1.0, tuple(Measurement(k, k, v, "") for k, v in vals.items())), side="r")
    assert sub.bsp["thigh_r"].mass_kg == pytest.approx(ref["thigh"][0], rel=1e-12)
    assert sub.bsp["hindfoot_r"].mass_kg == pytest.approx(0.8 * ref["foot"][0], rel=1e-12)


# --- swapped lateral/medial markers, every shipped protocol (issue #13, item 6) ------------

@pytest.fixture(scope="module")
def synthetic_walk(tmp_path_factory, trial, fullbody_trial):
    """``synthetic_walk(protocol)``: :func:`_synthetic_markers`, made once per protocol."""
    cache = {}

    def make(protocol):
        if protocol not in cache:
            cache[protocol] = _synthetic_markers(tmp_path_factory.mktemp(protocol), trial, fullbody_trial, protocol)
        return cache[protocol]

    return make


def _synthetic_markers(tmp_path, trial, fullbody_trial, protocol, *, drop=()):
    """A short synthetic walk of ``protocol`` (:func:`gaitlib.studies.synthetic.make_synthetic_trial`),
    loaded back: HBM2 placed from the real trial, the Plug-in-Gait sets from the full-body
    walk (which has the optional medial markers MEC/MMA), thesis37 from its template.
    ``drop``: template labels left out."""
    import warnings

    from gaitlib.core.errors import GaitlibWarning
    from gaitlib.io.trial import load_trial
    from gaitlib.studies.synthetic import make_synthetic_trial, template_cloud

    source = trial if protocol == "hbm2" else fullbody_trial
    frame = {lab: source.marker(lab)[100] for lab in source.labels}
    if protocol == "thesis37":
        template = template_cloud("thesis37", frame)
    else:
        label_of = load_protocol(protocol).resolve(source.labels).label_of
        template = {lab: frame[lab] for lab in label_of.values()}
    template = {k: v for k, v in template.items() if k not in drop}
    processing = {k: v for k, v in source.subject.processing.items() if k not in ("Bodymass", "Height")}
    # subject and length as tests/test_synthetic.py, whose plates carry the centre of pressure
    mass_kg, height_m = (55.3, 1.72) if protocol == "hbm2" else (85.8, 1.735)
    syn = make_synthetic_trial(tmp_path / f"{protocol}.c3d", protocol, template, mass_kg=mass_kg, height_m=height_m,
                               processing=processing, duration_s=1.2 if protocol == "thesis37" else 1.4,
                               project=protocol != "thesis37", origin_depth_m=0.04)
    with warnings.catch_warnings():  # the synthetic plates' centre-of-pressure warnings: not this test's business
        warnings.simplefilter("ignore", GaitlibWarning)
        return load_trial(syn.path)


def _swap(trial, a: str, b: str):
    from dataclasses import replace

    labels = list(trial.labels)
    i, j = labels.index(a), labels.index(b)
    labels[i], labels[j] = b, a
    return replace(trial, labels=tuple(labels))


@pytest.mark.parametrize("protocol, lateral, medial", [
    ("hbm2", "LLEK", "LMEK"),
    ("pig_lower", "RKNE", "RMEC"),
    ("pig_lower", "LANK", "LMMA"),
    ("pig_full", "LKNE", "LMEC"),
    ("pig_full", "RANK", "RMMA"),
    ("thesis37", "RMT5", "RMT1"),
    ("thesis37", "LMT5", "LMT1"),
])
def test_swapped_lateral_medial_pair_is_named_in_every_protocol(synthetic_walk, protocol, lateral, medial):
    """A synthetic walk of each protocol passes the check as written and is refused, naming
    both markers, once a lateral/medial pair's labels are exchanged."""
    import warnings

    from gaitlib.io.checks import check_lateral_medial
    from gaitlib.core.errors import PlausibilityError

    walk = synthetic_walk(protocol)
    resolved = load_protocol(protocol).resolve(walk.labels)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_lateral_medial(walk, resolved)
    swapped = _swap(walk, lateral, medial)
    with pytest.raises(PlausibilityError, match=f"markers {lateral} and {medial} look swapped.* in 100 % of frames"):
        check_lateral_medial(swapped, load_protocol(protocol).resolve(swapped.labels))


def test_lateral_medial_check_is_skipped_without_medial_markers(tmp_path, trial, fullbody_trial):
    """Plug-in-Gait without its optional medial markers, and thesis37's knees and ankles (no
    medial marker in Table 3.3), have no pair to check: no error and no warning, even where
    the left/right lateral markers of the knees are exchanged; the tables say why."""
    import warnings

    from gaitlib.io.checks import check_lateral_medial

    medial = ("LMEC", "RMEC", "LMMA", "RMMA")
    walk = _synthetic_markers(tmp_path, trial, fullbody_trial, "pig_lower", drop=medial)
    assert not set(medial) & set(walk.labels)
    resolved = load_protocol("pig_lower").resolve(walk.labels)
    pairs = [p for side in resolved.protocol.lateral_medial.values() for p in side]
    assert len(pairs) == 4 and not any(all(m in resolved.label_of for m in p) for p in pairs)
    t37 = load_protocol("thesis37")
    checked = {m for side in t37.lateral_medial.values() for p in side for m in p}
    knees_ankles = {mid for mid, m in t37.markerset.markers.items() if m.segment in ("RT", "LT", "RS", "LS")}
    assert checked and not checked & knees_ankles
    text = (LIB / "tables" / "markersets" / "thesis37.toml").read_text(encoding="utf-8")
    assert "no\n# medial knee or ankle marker" in text
    assert "medial markers (MEC, MMA) are optional" in (LIB / "tables" / "markersets" / "pig_lower.toml").read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_lateral_medial(walk, resolved)
        check_lateral_medial(_swap(walk, "LKNE", "RKNE"), load_protocol("pig_lower").resolve(walk.labels))


# --- real lab files as they come (issue 22) -----------------------------------------------

def test_auto_detection_uses_markers_with_data(tmp_path, fullbody_file, capsys):
    """The full-body Plug-in-Gait walk with every upper-body marker left in the label list but
    empty for the whole trial (half written as gaps with a negative residual, half as
    (0, 0, 0)): ``auto`` picks ``pig_lower`` — it used to pick ``pig_full`` and crash in the
    model fit — and the joint moments equal those of the original file run with
    ``--markerset pig_lower``."""
    import ezc3d

    from gaitlib.apps.cli import main
    from gaitlib.io.trial import load_trial

    full = load_trial(fullbody_file)
    upper = sorted(set(load_protocol("pig_full").resolve(full.labels).label_of.values())
                   - set(load_protocol("pig_lower").resolve(full.labels).label_of.values()))
    assert len(upper) >= 15
    c = ezc3d.c3d(str(fullbody_file))
    labels = list(c["parameters"]["POINT"]["LABELS"]["value"])
    for k, lab in enumerate(upper):
        j = labels.index(lab)
        if k % 2:
            c["data"]["points"][:3, j, :] = 0.0
        else:
            c["data"]["points"][:3, j, :] = np.nan
            c["data"]["meta_points"]["residuals"][0, j, :] = -1.0
    copy = tmp_path / "upper_body_empty.c3d"
    c.write(str(copy))
    emptied = load_trial(copy)
    assert sorted(emptied.empty_labels) == upper
    assert detect_protocol(emptied.labels, empty=emptied.empty_labels).protocol.name == "pig_lower"
    assert main(["ida", str(copy), "--out", str(tmp_path / "auto")]) == 0
    assert "marker protocol: pig_lower (detected)" in capsys.readouterr().err
    assert main(["ida", str(fullbody_file), "--out", str(tmp_path / "forced"), "--markerset", "pig_lower"]) == 0
    auto = np.genfromtxt(tmp_path / "auto" / "joint_moments.csv", delimiter=",", names=True)
    forced = np.genfromtxt(tmp_path / "forced" / "joint_moments.csv", delimiter=",", names=True)
    assert auto.dtype.names == forced.dtype.names and len(auto) == len(forced) == full.n_frames
    for name in auto.dtype.names:
        np.testing.assert_allclose(auto[name], forced[name], rtol=1e-7, atol=1e-9, equal_nan=True)


def test_thesis_marker_ids_are_accepted_as_labels(synthetic_walk, tmp_path):
    """A thesis37 walk labelled with the thesis's own ids M1 … M37 (Table 3.3 / A.1) instead
    of our labels: read (the lab frame from M7, M14, M15), detected by ``auto`` as thesis37 and
    accepted by it, with the same markers and joint centres as the labelled file."""
    import warnings

    import ezc3d

    from gaitlib.core.errors import GaitlibWarning
    from gaitlib.io.trial import load_trial
    from gaitlib.protocols.protocol import resolve_protocol

    walk = synthetic_walk("thesis37")
    ms = load_markerset("thesis37")
    to_id = {m.label: m.id for m in ms.markers.values()}
    c = ezc3d.c3d(str(walk.path))
    c["parameters"]["POINT"]["LABELS"]["value"] = [to_id.get(lab, lab) for lab in c["parameters"]["POINT"]["LABELS"]["value"]]
    copy = tmp_path / "thesis_ids.c3d"
    c.write(str(copy))
    with warnings.catch_warnings():  # the synthetic plates' centre-of-pressure warnings, as in _synthetic_markers
        warnings.simplefilter("ignore", GaitlibWarning)
        ids = load_trial(copy)
    assert set(ids.labels) == set(ms.markers) and len(ids.labels) == 37
    order = [ids.labels.index(to_id[lab]) for lab in walk.labels]
    np.testing.assert_array_equal(ids.markers_m[:, order], walk.markers_m)
    np.testing.assert_array_equal(ids.lab_from_c3d, walk.lab_from_c3d)
    r = detect_protocol(ids.labels)
    assert r.protocol.name == "thesis37" and r.label_of == {mid: mid for mid in ms.markers}
    assert resolve_protocol(ids, "thesis37").ok
    _, jc_ids = C_markers.joint_targets(ids, protocol="thesis37", filter="none")
    _, jc = C_markers.joint_targets(walk, protocol="thesis37", filter="none")
    for j in ms.joints:
        np.testing.assert_array_equal(jc_ids.joint(j), jc.joint(j))


@pytest.mark.parametrize("name, rel", [("PiG_Motion3_FF", 0.007), ("fullbody_walk", 0.006), ("fullbody_curve", 0.013)])
def test_leg_length_measured_on_the_markers_matches_the_labs(name, rel):
    """Plug-in-Gait's leg length (ASIS to medial malleolus via the knee) measured on the markers
    when PROCESSING lacks it, against the value the lab stored (its own measurement): within
    0.6–1.3 %. Motion3_FF has no medial malleolus marker (lateral path), the pyc3dsample walks do."""
    from gaitlib.io import data
    from gaitlib.io.trial import load_trial
    from gaitlib.protocols.protocol import resolve_protocol

    trial = load_trial(data.btk_path(name) if name.startswith("PiG") else data.fullbody_trial_path(name))
    r = resolve_protocol(trial)
    values, sources = protocol_parameters(r, {}, height_m=1.7, mass_kg=70.0,
                                          markers={m: trial.marker(lab) for m, lab in r.label_of.items()})
    for side in "rl":
        assert sources[f"leg_length_{side}"].startswith("markers:dist(")
        lab_mm = trial.subject.processing[f"{side.upper()}LegLength"]
        assert values[f"leg_length_{side}"] == pytest.approx(lab_mm * 1e-3, rel=rel)
    with pytest.raises(MissingParametersError, match="leg_length_l"):
        protocol_parameters(r, {}, height_m=1.7, mass_kg=70.0)  # without markers: no source
