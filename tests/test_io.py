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
