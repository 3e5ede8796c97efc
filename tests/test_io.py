"""gaitlib.io: C3D → SI arrays in the lab frame; conventions checked against the data, a
synthetic file of known content and ezc3d's own force-plate processing; every promised fault."""

from __future__ import annotations

import numpy as np
import pytest

from gaitlib.core import errors
from gaitlib.io import trial as gio
from tests.conftest import write_synthetic_c3d


# ----------------------------------------------------------------- the real trial

def test_trial_shape_rates_subject(trial):
    assert trial.markers_m.shape == (1206, 26, 3)
    assert trial.marker_rate_hz == 100.0 and trial.analog_rate_hz == 1000.0
    assert trial.plates[0].force_N.shape == (12060, 3)
    assert trial.subject.mass_kg == pytest.approx(55.326, abs=1e-3)
    assert trial.subject.height_m == pytest.approx(1.7197, abs=1e-4)
    assert trial.subject.knee_width_m["left"] == pytest.approx(0.10575, abs=1e-5)
    assert trial.time_s[0] == pytest.approx(0.44)


def test_lab_axes_follow_the_subject(trial):
    """X forward: ASIS ahead of PSIS; Y left: left markers at larger Y; Z up, pelvis ~1 m."""
    asis = 0.5 * (trial.marker("LASIS") + trial.marker("RASIS"))
    psis = 0.5 * (trial.marker("LPSIS") + trial.marker("RPSIS"))
    d = (asis - psis).mean(axis=0)
    assert d[0] > 0.1 and abs(d[1]) < 0.03
    assert (trial.marker("LASIS")[:, 1] > trial.marker("RASIS")[:, 1]).all()
    assert 0.9 < asis[:, 2].mean() < 1.1  # metres
    assert np.linalg.det(trial.lab_from_c3d) == pytest.approx(1.0)


def test_ground_reaction_is_on_the_subject(trial):
    """Vertical reaction ≈ body weight on average; braking (−X) just after foot strike."""
    total = sum(p.force_N for p in trial.plates)
    assert total[:, 2].mean() == pytest.approx(trial.subject.mass_kg * 9.81, rel=0.02)
    plate = trial.plates[1]  # right belt
    t = trial.analog_time_s
    for e in trial.events_of("right", "foot_strike")[1:6]:
        i = int(np.searchsorted(t, e.time_s))
        assert plate.force_N[i:i + 150, 0].min() < -20.0  # braking in early stance
        assert plate.force_N[i + 150, 2] > 200.0
    for e in trial.events_of("right", "foot_off")[1:6]:
        i = int(np.searchsorted(t, e.time_s))
        assert plate.force_N[i - 150:i, 0].max() > 20.0  # propulsion before foot off


def test_treadmill_heel_moves_backwards_in_stance(trial):
    heel = trial.marker("RHEE")
    strike = trial.events_of("right", "foot_strike")[2].frame
    assert heel[strike + 40, 0] < heel[strike + 5, 0] - 0.3


def test_cop_and_force_match_ezc3d_processing(trial, trial_file):
    """An independent implementation: ezc3d's force-platform filter (C3D axes)."""
    import ezc3d

    c = ezc3d.c3d(str(trial_file), extract_forceplat_data=True)
    R = trial.lab_from_c3d
    for k, plate in enumerate(trial.plates):
        ref = c["data"]["platform"][k]
        f_ref = ref["force"].T @ R.T
        np.testing.assert_allclose(plate.force_N, f_ref, atol=1e-6)
        cop_ref = (ref["center_of_pressure"].T * 1e-3) @ R.T
        ours = plate.cop_m(threshold_N=100.0)
        ok = np.isfinite(ours[:, 0])
        assert ok.sum() > 3000
        np.testing.assert_allclose(ours[ok, :2], cop_ref[ok, :2], atol=1e-6)


def test_resampling_is_centred_block_mean(trial):
    plate = trial.plates[0]
    low = trial.plates_at_marker_rate()[0]
    assert low.force_N.shape == (1206, 3)
    k = 500
    np.testing.assert_allclose(low.force_N[k], plate.force_N[10 * k - 5:10 * k + 5].mean(axis=0))


def test_model_outputs_converted_to_si(trial):
    knee = trial.model_output("LKneeAngles")
    assert knee.unit == "rad" and knee.kind == "angle"
    assert 0.9 < knee.values[:, 0].max() < 1.4  # ~60–75° peak knee flexion
    with pytest.raises(KeyError, match="no model output"):
        trial.model_output("NoSuchOutput")


def test_pig_forces_moments_powers_are_labelled_per_kg(trial):
    """Plug-in-Gait normalises kinetics by body mass: the vertical ground reaction peaks near
    1.2 body weights = about 12 N/kg, so "N" would be 55× too small for the subject."""
    grf = trial.model_output("LGroundReactionForce")
    assert grf.unit == "N/kg" and 9.0 < np.nanmax(np.abs(grf.values[:, 2])) < 15.0
    assert trial.model_output("LHipMoment").unit == "N·m/kg"
    assert trial.model_output("LAnklePower").unit == "W/kg"


def test_pig_bone_points_are_in_the_lab_frame(trial):
    """PiG's femur origin is its knee joint centre: in the lab frame it lies within a few cm
    of the epicondyle markers' midpoint (not so in C3D axes, which the trial rotates)."""
    assert not np.allclose(trial.lab_from_c3d, np.eye(3))
    for side in ("L", "R"):
        origin = trial.model_output(f"{side}FEO")
        assert origin.kind == "bone" and origin.unit == "m"
        knee = 0.5 * (trial.marker(f"{side}LEK") + trial.marker(f"{side}MEK"))
        d = np.linalg.norm(origin.values - knee, axis=1)
        assert np.median(d) < 0.06
        lateral = trial.model_output(f"{side}FEL").values - origin.values
        assert np.median(lateral[:, 1]) > 0  # PiG's lateral axis points to the subject's left (+Y)


def test_pig_moments_are_per_kg(trial):
    """Plug-in-Gait's ankle moment × mass has the size of the ground reaction's moment about
    the ankle (slope ≈ 1 in stance); taken at face value it would be ~55× too small."""
    plates = trial.plates_at_marker_rate()
    ankle = 0.5 * (trial.marker("RLM") + trial.marker("RMM"))
    grf = -plates[1].moment_about(ankle)[:, 1]
    pig = trial.pig_joint_moment_Nm("RAnkleMoment")[:, 0]
    sel = plates[1].force_N[:, 2] > 200
    slope = (grf[sel] @ pig[sel]) / (grf[sel] @ grf[sel])
    assert 0.6 < slope < 1.4


def test_events_from_file(trial):
    assert len(trial.events) == 43
    fs = trial.events_of("left", "foot_strike")
    assert len(fs) == 11 and fs[0].time_s == pytest.approx(1.07)
    assert fs[0].frame == 63  # 1.07 s × 100 Hz − 44 (first stored frame)


# ----------------------------------------------------------------- synthetic file, known answer

def _plate_case(tmp_path, *, sign: int = 1, moment_unit: str = "Nmm"):
    """Plate lying in z = 0 with its own axes x = −X, y = +Y, z = −Z (as a Motek plate),
    centre (0.25, 0, 0) m, origin 1 mm below the surface. A subject pushes at COP
    p = (0.30, 0.10, 0) m with force F = (30, −20, 600) N and free moment Tz = 2 N·m."""
    corners = np.array([[0, 850, 0], [500, 850, 0], [500, -850, 0], [0, -850, 0]], float)
    origin_local = np.array([250.0, 0.0, 1.0])  # mm, plate axes
    R = np.array([[-1, 0, 0], [0, 1, 0], [0, 0, -1]], float)  # columns: plate axes in lab
    centre = corners.mean(axis=0) * 1e-3
    o = centre + R @ origin_local * 1e-3
    F = np.array([30.0, -20.0, 600.0])
    p = np.array([0.30, 0.10, 0.0])
    M = np.cross(p - o, F) + np.array([0, 0, 2.0])
    scale = 1e3 if moment_unit == "Nmm" else 1.0
    local = np.concatenate([R.T @ F, R.T @ M * scale]) * sign
    n = 20
    wrench = np.tile(local, (n * 10, 1))
    # pelvis markers 1 m up, subject facing +X (C3D axes = lab axes)
    markers = {name: np.tile(np.array(xyz, float), (n, 1)) for name, xyz in
               {"LASIS": (100, 120, 1000), "RASIS": (100, -120, 1000),
                "LPSIS": (-60, 50, 1010), "RPSIS": (-60, -50, 1010)}.items()}
    path = write_synthetic_c3d(tmp_path / "synthetic.c3d", markers_mm=markers, plate_corners_mm=corners,
                               plate_origin_mm=origin_local, plate_wrench_local=wrench, moment_unit=moment_unit)
    return path, F, p, o


@pytest.mark.parametrize("sign", [1, -1])
def test_synthetic_plate_wrench_cop_free_moment(tmp_path, sign):
    path, F, p, o = _plate_case(tmp_path, sign=sign)
    trial = gio.load_trial(path)
    np.testing.assert_allclose(trial.lab_from_c3d, np.eye(3))
    plate = trial.plates[0]
    assert plate.sign == sign
    np.testing.assert_allclose(plate.origin_m, o, atol=1e-9)
    np.testing.assert_allclose(plate.force_N[0], F, atol=1e-4)
    np.testing.assert_allclose(plate.cop_m()[0], p, atol=1e-6)
    np.testing.assert_allclose(plate.free_moment_Nm()[0], 2.0, atol=1e-4)
    np.testing.assert_allclose(trial.marker("LASIS")[0], [0.1, 0.12, 1.0], atol=1e-6)


def test_synthetic_moment_unit_nm(tmp_path):
    path, F, p, o = _plate_case(tmp_path, moment_unit="Nm")
    np.testing.assert_allclose(gio.load_trial(path).plates[0].cop_m()[0], p, atol=1e-6)


# ----------------------------------------------------------------- faults

def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        gio.load_trial(tmp_path / "nope.c3d")


def test_not_a_c3d(tmp_path):
    bad = tmp_path / "text.c3d"
    bad.write_text("x" * 2000)
    with pytest.raises(errors.C3DReadError, match="not a C3D"):
        gio.load_trial(bad)


def test_truncated_c3d(tmp_path, trial_file):
    bad = tmp_path / "truncated.c3d"
    bad.write_bytes(trial_file.read_bytes()[:40_000])
    with pytest.raises(errors.C3DReadError):
        gio.load_trial(bad)


def test_missing_required_markers_are_listed(trial_file):
    with pytest.raises(errors.MissingMarkersError) as err:
        gio.load_trial(trial_file, required_markers=["LASIS", "LTOE", "RTOE"])
    assert err.value.missing == ("LTOE", "RTOE")
    assert "LTOE" in str(err.value) and "RTOE" in str(err.value)


def _set_gap(c, label: str, first: int, last: int):
    labels = c["parameters"]["POINT"]["LABELS"]["value"]
    j = labels.index(label)
    pts = c["data"]["points"]
    pts[:, j, first:last + 1] = np.nan
    c["data"]["points"] = pts


def test_short_gap_filled_by_spline(modified_c3d, trial):
    path = modified_c3d(lambda c: _set_gap(c, "LLSHA", 300, 305))
    filled = gio.load_trial(path)
    assert filled.filled_gaps == {"LLSHA": [(300, 305)]}
    err = np.abs(filled.marker("LLSHA")[300:306] - trial.marker("LLSHA")[300:306]).max()
    assert err < 2e-3  # a 60 ms gap refilled within 2 mm of the measured path


def test_long_gap_refused_with_marker_and_frames(modified_c3d):
    path = modified_c3d(lambda c: _set_gap(c, "RHEE", 400, 450))
    with pytest.raises(errors.MarkerGapError, match=r"RHEE frames 400-450"):
        gio.load_trial(path, long_gaps="error")
    assert gio.load_trial(path, max_gap_frames=60).filled_gaps["RHEE"] == [(400, 450)]
    kept = gio.load_trial(path)  # default: kept as NaN and reported, never invented
    assert kept.unfilled_gaps["RHEE"] == [(400, 450)]
    assert np.isnan(kept.marker("RHEE")[400:451]).all() and np.isfinite(kept.marker("RHEE")[399]).all()


def test_gap_at_trial_start_refused(modified_c3d):
    path = modified_c3d(lambda c: _set_gap(c, "C7", 0, 2))
    with pytest.raises(errors.MarkerGapError, match="C7 frames 0-2"):
        gio.load_trial(path, long_gaps="error")
    assert gio.load_trial(path).unfilled_gaps == {"C7": [(0, 2)]}


def test_unknown_point_units(modified_c3d):
    def edit(c):
        c["parameters"]["POINT"]["UNITS"]["value"] = ["furlong"]

    with pytest.raises(errors.UnitError, match="furlong"):
        gio.load_trial(modified_c3d(edit))


def test_plates_without_corners(modified_c3d):
    def edit(c):
        c["parameters"]["FORCE_PLATFORM"]["CORNERS"]["value"] = np.zeros((3, 4, 2))

    with pytest.raises(errors.ForcePlateError, match="CORNERS"):
        gio.load_trial(modified_c3d(edit))


def test_missing_subject_mass(tmp_path):
    markers = {name: np.tile(np.array(xyz, float), (5, 1)) for name, xyz in
               {"LASIS": (100, 120, 1000), "RASIS": (100, -120, 1000),
                "LPSIS": (-60, 50, 1010), "RPSIS": (-60, -50, 1010)}.items()}
    path = write_synthetic_c3d(tmp_path / "nomass.c3d", markers_mm=markers, mass_kg=None)
    trial = gio.load_trial(path)
    assert trial.subject.mass_kg is None and trial.plates == ()
    with pytest.raises(errors.MissingSubjectDataError, match="body mass"):
        trial.subject.require_mass()


# ----------------------------------------------------------------- real lab files as they come (issue 22)

def _same_reading(a, b, *, atol=0.0):
    """Two readings of the same trial: labels, markers, plates, events, model outputs."""
    assert a.labels == b.labels and a.empty_labels == b.empty_labels
    np.testing.assert_allclose(a.markers_m, b.markers_m, atol=atol, equal_nan=True)
    np.testing.assert_array_equal(a.lab_from_c3d, b.lab_from_c3d)
    assert a.events == b.events
    for p, q in zip(a.plates, b.plates, strict=True):
        np.testing.assert_array_equal(p.force_N, q.force_N)
        np.testing.assert_array_equal(p.moment_Nm, q.moment_Nm)
    assert a.output_labels == b.output_labels
    for lab in a.output_labels:
        np.testing.assert_array_equal(a.model_output(lab).values, b.model_output(lab).values)


def _set_event_times(value):
    def edit(c):
        c["parameters"]["EVENT"]["TIMES"]["value"] = value(np.asarray(c["parameters"]["EVENT"]["TIMES"]["value"], float))
    return edit


def test_flat_event_times_are_read_like_the_2xn_layout(modified_c3d, trial):
    """EVENT:TIMES written as one flat list of 2N numbers (minutes, seconds interleaved: the
    2 × N array in the file's own storage order) gives the same 43 events as the 2 × N file."""
    path = modified_c3d(_set_event_times(lambda t: t.ravel(order="F")))
    import ezc3d

    assert np.asarray(ezc3d.c3d(str(path))["parameters"]["EVENT"]["TIMES"]["value"]).shape == (86,)
    flat = gio.load_trial(path)
    assert len(flat.events) == 43 and flat.events == trial.events


@pytest.mark.parametrize("value, words", [
    (lambda t: t.ravel(order="F")[:-1], r"EVENT:TIMES has shape \(85,\)"),
    (lambda t: t[:, :42], r"EVENT:TIMES holds 42 times as 2 × 42 for 43 EVENT:LABELS"),
    (lambda t: t[::-1].ravel(order="F"), r"EVENT:TIMES read as a flat list of 86 .* gives minutes .* not whole numbers"),
])
def test_inconsistent_event_times_are_refused(modified_c3d, value, words):
    with pytest.raises(errors.C3DReadError, match=words):
        gio.load_trial(modified_c3d(_set_event_times(value)))


def test_btk_walk_with_flat_event_times_keeps_its_events():
    """The real ``PiG_Motion-FlatFoot-Full.c3d`` (BTK, vendored) stores its 12 events' times as
    a flat list of 24; the old reading reshaped it to 2 × 12 and lost every event. Read now:
    12 events at the file's own seconds (every second value of the list), and each event the
    hybrid detector finds from the plates and the foot markers lies within 15 ms of a stored one."""
    import ezc3d

    from gaitlib.io.data import btk_path
    from gaitlib.motion import events

    path = btk_path("PiG_Motion-FlatFoot-Full")
    raw = np.asarray(ezc3d.c3d(str(path))["parameters"]["EVENT"]["TIMES"]["value"], float)
    assert raw.shape == (24,) and np.all(raw[0::2] == 0.0)
    trial = gio.load_trial(path)
    assert len(trial.events) == 12
    assert sorted(e.time_s for e in trial.events) == pytest.approx(sorted(raw[1::2]))
    assert len(trial.events_of("right", "foot_strike")) == 4 and len(trial.events_of("left", "foot_strike")) == 3
    detected = events.detect_events_hybrid(trial)
    assert len(detected) >= 5
    for d in detected:
        nearest = min(abs(e.time_s - d.time_s) for e in trial.events if (e.side, e.kind) == (d.side, d.kind))
        assert nearest < 0.015, d


def _prefixed(prefix: str, *, group: bool, second: str | None = None):
    """Vicon's subject prefixes: every point label (and the PiG output lists) as
    ``<prefix><label>``; with ``group``, SUBJECTS:USES_PREFIXES = 1 and LABEL_PREFIXES; with
    ``second``, the last labels carry another subject's prefix."""
    def edit(c):
        point = c["parameters"]["POINT"]
        labels = [prefix + lab for lab in point["LABELS"]["value"]]
        if second:
            labels[-5:] = [second + lab[len(prefix):] for lab in labels[-5:]]
        point["LABELS"]["value"] = labels
        for g in ("ANGLES", "FORCES", "MOMENTS", "POWERS", "MODELED_MARKERS"):
            point[g]["value"] = [prefix + lab for lab in point[g]["value"]]
        if group:
            c["parameters"]["SUBJECTS"]["USES_PREFIXES"]["value"] = [1]
            c.add_parameter("SUBJECTS", "LABEL_PREFIXES", [prefix] + ([second] if second else []))
        else:
            del c["parameters"]["SUBJECTS"]
    return edit


@pytest.mark.parametrize("group", [True, False])
def test_subject_prefixes_are_stripped(modified_c3d, trial, group):
    """``SI02:LASIS`` with SUBJECTS:USES_PREFIXES = 1 and LABEL_PREFIXES = SI02:, or with no
    SUBJECTS group but the one ``Name:`` prefix on every label: the same reading as the file."""
    path = modified_c3d(_prefixed("SI02:", group=group))
    _same_reading(gio.load_trial(path), trial)


def test_labels_of_two_subjects_are_refused(modified_c3d):
    with pytest.raises(errors.C3DReadError, match=r"prefixes of 2 subjects \(SI02:, Anna:"):
        gio.load_trial(modified_c3d(_prefixed("SI02:", group=True, second="Anna:")))


def test_lower_case_labels_resolve_case_insensitively(modified_c3d, trial):
    """Every label in lower case (``lasis``, ``rhee``…, the PiG outputs too): the protocol is
    still detected, each marker id resolves to the lower-case label, and the trial reads the same."""
    from gaitlib.protocols.protocol import detect_protocol

    def edit(c):
        point = c["parameters"]["POINT"]
        point["LABELS"]["value"] = [lab.lower() for lab in point["LABELS"]["value"]]
        for g in ("ANGLES", "FORCES", "MOMENTS", "POWERS", "MODELED_MARKERS"):
            point[g]["value"] = [lab.lower() for lab in point[g]["value"]]

    low = gio.load_trial(modified_c3d(edit))
    assert low.labels == tuple(lab.lower() for lab in trial.labels)
    np.testing.assert_array_equal(low.markers_m, trial.markers_m)
    np.testing.assert_array_equal(low.lab_from_c3d, trial.lab_from_c3d)
    assert low.output_labels == tuple(lab.lower() for lab in trial.output_labels)
    r, r0 = detect_protocol(low.labels), detect_protocol(trial.labels)
    assert r.protocol.name == r0.protocol.name == "hbm2"
    assert r.label_of == {k: v.lower() for k, v in r0.label_of.items()}


def _set_points(label: str, first: int, last: int, *, zero: bool = False, residual: float | None = None):
    def edit(c):
        j = list(c["parameters"]["POINT"]["LABELS"]["value"]).index(label)
        if zero:
            c["data"]["points"][:3, j, first:last + 1] = 0.0
        if residual is not None:
            c["data"]["meta_points"]["residuals"][0, j, first:last + 1] = residual
    return edit


@pytest.mark.parametrize("how", [{"zero": True}, {"residual": -1.0}])
def test_zero_and_negative_residual_samples_are_gaps(modified_c3d, trial, how):
    """(0, 0, 0) written for a marker not seen, or a negative residual (Vicon's gap): a gap,
    filled like a NaN gap — within 2 mm of the measured path — and the rest unchanged."""
    gapped = gio.load_trial(modified_c3d(_set_points("LLSHA", 300, 305, **how)))
    assert gapped.filled_gaps == {"LLSHA": [(300, 305)]}
    err = np.abs(gapped.marker("LLSHA")[300:306] - trial.marker("LLSHA")[300:306]).max()
    assert err < 2e-3
    keep = np.ones(trial.n_frames, bool)
    keep[300:306] = False
    np.testing.assert_array_equal(gapped.markers_m[keep], trial.markers_m[keep])


def test_gap_rule_on_coordinates_and_residuals():
    """The rule itself (no reader involved): non-finite, exact (0, 0, 0), or residual < 0."""
    m = np.array([[[1.0, 2, 3], [0, 0, 0], [np.nan, 1, 1], [0, 0, 1]]])
    np.testing.assert_array_equal(gio.gap_mask(m), [[False, True, True, False]])
    np.testing.assert_array_equal(gio.gap_mask(m, np.array([[-1.0, 0, 0, 0.5]])), [[True, True, True, False]])


def test_marker_empty_for_the_whole_trial_is_named_as_such(modified_c3d, trial):
    """A label whose every sample is (0, 0, 0): left out of the labels (protocol detection sees
    only markers with data), listed in ``empty_labels``, and named as empty — not missing —
    when needed."""
    empty = gio.load_trial(modified_c3d(_set_points("RHEE", 0, trial.n_frames - 1, zero=True)))
    assert empty.empty_labels == ("RHEE",) and "RHEE" not in empty.labels
    np.testing.assert_array_equal(empty.markers_m, np.delete(trial.markers_m, trial.labels.index("RHEE"), axis=1))
    with pytest.raises(errors.MissingMarkersError, match=r"RHEE is in the file but empty \(no sample in the whole trial\)"):
        empty.marker("RHEE")
    with pytest.raises(errors.MissingMarkersError, match=r"RHEE is in the file but empty.*missing required markers: XHEE"):
        gio.load_trial(empty.path, required_markers=["RHEE", "XHEE"])
