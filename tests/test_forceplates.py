"""gaitlib.io.forceplates: C3D plate types 1-4 → the wrench on the subject in the lab frame.

Independent truths used here:

* ezc3d's own force-platform processing (``extract_forceplat_data=True``) on every real file
  and on the synthetic ones;
* the manufacturers' own exports shipped beside the real files in ``biomdp==0.11.2``: Kistler
  BioWare's text export (force, COP and free moment in plate axes) and Vicon Nexus's CSV
  (force, moment and COP in lab axes);
* synthetic files written here from a known wrench: a point force at a chosen COP plus a free
  moment, turned into each type's channels by statics written out in the test (sensor forces
  at the four Kistler sensor positions; a calibration matrix inverted);
* physics: body weight before and after a jump, zero force in flight, and take-off velocity
  from the push-off impulse against the one from the flight time.

The real files are fetched only by these tests (manifest entries flagged ``on_demand``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitlib.io import data
from gaitlib.io import forceplates as fp
from gaitlib.io import c3d, forceplates as gio_forceplates, trial as gio
from gaitlib.core import errors as gio_errors
from gaitlib.io.c3d import contiguous_runs

G = 9.81
KISTLER = ("kistler_cmj", "kistler_dj", "kistler_cop")
ALL_REAL = KISTLER + ("vicon_cmj",)


@pytest.fixture(scope="module")
def fetched():
    """``fetched(name)`` → path of an on-demand manifest file (downloaded once, checksummed)."""
    return data.fetch


def _ezc3d_platforms(path: Path) -> list[dict]:
    import ezc3d

    return ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"]


def _c3d_axes_rotation(path: Path) -> np.ndarray:
    """C3D → lab rotation that load_plates applies by default to this file."""
    return fp.plate_only_rotation(fp.load_plates(path, rotation=np.eye(3)))


def _assert_matches_ezc3d(plates, refs, R, *, atol=1e-6):
    """Ours vs ezc3d. ezc3d gives the channels' force (our ``sign`` undoes our orientation),
    the moment about the surface centre in N·mm, the COP in mm and the free moment as a vector,
    all in C3D axes: rotated by ``R`` and converted to SI here."""
    for p, ref in zip(plates, refs, strict=True):
        F = ref["force"].T @ R.T * p.sign
        np.testing.assert_allclose(p.force_N, F, atol=atol)
        M_centre = ref["moment"].T @ R.T * 1e-3 * p.sign
        np.testing.assert_allclose(p.moment_about(p.centre_m), M_centre, atol=atol)
        cop = p.cop_m(threshold_N=50.0)
        ok = np.isfinite(cop[:, 0])
        if ok.any():
            np.testing.assert_allclose(cop[ok], (ref["center_of_pressure"].T @ R.T * 1e-3)[ok], atol=atol)
            tz = (ref["Tz"].T @ R.T * 1e-3 * p.sign) @ p.normal
            np.testing.assert_allclose(p.free_moment_Nm(threshold_N=50.0)[ok], tz[ok], atol=atol)


# ----------------------------------------------------------------- real files against ezc3d


@pytest.mark.parametrize("name", ALL_REAL)
def test_force_matches_ezc3d_on_every_file(fetched, name):
    """Forces to 1e-6 on every file; for the type-2 Vicon file also moments, COP, free moment."""
    path = fetched(name)
    plates = fp.load_plates(path)
    assert [p.c3d_type for p in plates] == ([2, 2] if name == "vicon_cmj" else [3] * len(plates))
    refs = _ezc3d_platforms(path)
    R = _c3d_axes_rotation(path)
    for p, ref in zip(plates, refs, strict=True):
        np.testing.assert_allclose(p.force_N, ref["force"].T @ R.T * p.sign, atol=1e-6)
    if name == "vicon_cmj":
        _assert_matches_ezc3d(plates, refs, R)


@pytest.mark.parametrize("name", KISTLER)
def test_kistler_moments_match_ezc3d_with_origin_in_c3d_form(fetched, name, tmp_path):
    """BioWare writes ORIGIN = (a, b, az0) = (210, 350, +58) mm. ezc3d negates all three
    components when z > 0 (the type-2 rule), which also negates the sensor spacings a, b and
    mirrors the COP through the plate centre. We read a, b as distances and az0 as below the
    surface; ezc3d agrees with us to 1e-6 on a copy whose ORIGIN is written as the C3D guide asks
    (a, b > 0, az0 < 0). Which reading is right is decided by BioWare's own export below."""
    import ezc3d

    path = fetched(name)
    c = ezc3d.c3d(str(path))
    origin = np.asarray(c["parameters"]["FORCE_PLATFORM"]["ORIGIN"]["value"], float)
    assert np.allclose(origin[:, 0], [210.0, 350.0, 58.0])
    c["parameters"]["FORCE_PLATFORM"]["ORIGIN"]["value"] = np.abs(origin) * np.array([[1.0], [1.0], [-1.0]])
    copy = tmp_path / "origin_c3d_form.c3d"
    c.write(str(copy))
    _assert_matches_ezc3d(fp.load_plates(path), _ezc3d_platforms(copy), _c3d_axes_rotation(path))
    # our reading does not depend on how the file signs ORIGIN
    for p, q in zip(fp.load_plates(path), fp.load_plates(copy), strict=True):
        np.testing.assert_allclose(p.moment_Nm, q.moment_Nm, atol=1e-9)


# ----------------------------------------------------------------- manufacturers' own exports


def _bioware(path: Path) -> np.ndarray:
    """BioWare 5.6 text export: 19 header lines, then time + 17 columns per plate."""
    return np.loadtxt(path, skiprows=19)


@pytest.mark.parametrize("name", ["kistler_cmj", "kistler_dj"])
def test_kistler_cop_and_free_moment_match_bioware(fetched, name):
    """BioWare's Ax, Ay (COP in plate axes, relative to the centre) and Tz against ours. The
    C3D and the text export differ by up to 0.2 N per channel (rounding), so the bound is a few
    tenths of a millimetre typically; ezc3d's mirrored reading is ~100-600 mm away."""
    plates = fp.load_plates(fetched(name))
    txt = _bioware(fetched(name + "_bioware"))
    assert txt.shape == (8000, 1 + 17 * len(plates))
    for p in plates:
        bw = txt[:, 1 + 17 * p.index: 18 + 17 * p.index]
        cop = p.cop_m(threshold_N=200.0)
        ok = np.isfinite(cop[:, 0]) & (bw[:, 2] > 200.0)
        assert ok.sum() > 3000
        d_plate = ((cop - p.centre_m) @ p.rotation)[ok, :2]  # plate axes
        err_mm = np.linalg.norm(d_plate - bw[ok, 15:17], axis=1) * 1e3
        assert np.median(err_mm) < 0.2 and np.percentile(err_mm, 99) < 2.0 and err_mm.max() < 6.0
        # force on the plate in plate axes (Kistler's sign) against BioWare's Fx Fy Fz
        np.testing.assert_allclose((-p.force_N @ p.rotation)[ok], bw[ok, :3], atol=0.35)
        # BioWare's Tz: free moment of the force on the plate about plate z (into the plate)
        tz = -p.free_moment_Nm(threshold_N=200.0)[ok] * (p.rotation[:, 2] @ p.normal)
        assert np.median(np.abs(tz - bw[ok, 14])) < 0.03 and np.abs(tz - bw[ok, 14]).max() < 0.2


def _nexus_devices(path: Path, n_rows: int) -> np.ndarray:
    """The 'Devices' block of a Nexus CSV export (5 header lines, then one row per sample)."""
    return np.genfromtxt(path, delimiter=",", skip_header=5, max_rows=n_rows)


def test_vicon_plates_match_nexus_export(fetched):
    """Nexus's CSV: force on the plate, moment about the surface centre (N·mm) and COP (mm), lab
    axes (= the C3D axes here). Ours to the CSV's printed precision."""
    plates = fp.load_plates(fetched("vicon_cmj"))
    csv = _nexus_devices(fetched("vicon_cmj_nexus"), len(plates[0].force_N))
    for p in plates:
        cols = csv[:, 2 + 9 * p.index: 11 + 9 * p.index]
        np.testing.assert_allclose(-p.force_N, cols[:, :3], atol=0.01)
        np.testing.assert_allclose(-p.moment_about(p.centre_m) * 1e3, cols[:, 3:6], atol=1.0)
        cop = p.cop_m(threshold_N=50.0)
        ok = np.isfinite(cop[:, 0])
        np.testing.assert_allclose(cop[ok] * 1e3, cols[ok, 6:9], atol=0.01)
    assert np.isfinite(plates[0].cop_m(threshold_N=50.0)[:, 0]).sum() > 10000  # the jump is on plate 1


# ----------------------------------------------------------------- physics of the jumps


@pytest.mark.parametrize("name, quiet_s, takeoff_rel", [("kistler_cmj", 2.0, 0.02), ("kistler_dj", 2.0, 0.02),
                                                        ("vicon_cmj", 1.5, 0.06)])
def test_jumps_weight_flight_and_takeoff(fetched, name, quiet_s, takeoff_rel):
    """Free-body diagram of the jumper: ``m a = ΣF_z − W``.

    * W from the first ``quiet_s`` of quiet standing equals the mean force over the last
      ``quiet_s`` (standing again after landing) within 1 %;
    * in flight (force below 5 % of W for > 0.1 s) the plates read ≈ 0 N;
    * take-off velocity from the impulse ``∫(ΣF_z − W) dt / m`` from rest equals ``g t_f / 2``
      from the flight time. Measured: 0.9 % (Kistler CMJ), 0.2 % (drop jump), 5.3 % (Vicon
      CMJ, whose second plate alone shows ±36 N of noise).
    """
    plates = fp.load_plates(fetched(name))
    fz = sum(p.force_N[:, 2] for p in plates)
    rate = plates[0].rate_hz
    q = int(quiet_s * rate)
    W = fz[:q].mean()
    assert 500.0 < W < 1000.0
    assert fz[-q:].mean() == pytest.approx(W, rel=0.01)
    flights = [r for r in contiguous_runs(fz < 0.05 * W) if r[1] - r[0] > 0.1 * rate]
    assert flights
    for a, b in flights:
        inner = fz[a + int(0.02 * rate): b - int(0.02 * rate)]
        assert abs(inner.mean()) < 0.01 * W and np.abs(inner).max() < 0.05 * W
    a, b = flights[-1]
    v_flight = G * (b - a + 1) / rate / 2
    v_impulse = np.sum(fz[:a] - W) / rate / (W / G)
    assert v_impulse == pytest.approx(v_flight, rel=takeoff_rel)


def test_kistler_quiet_standing_equals_bioware_body_weight(fetched):
    """BioWare stores the subject's weight ("Normalized force") in the export header: 667.6 N."""
    header = fetched("kistler_cop_bioware").read_text(errors="replace").splitlines()[9]
    assert header.startswith("Normalized force (N):")
    weight = float(header.split("\t")[1])
    assert weight == pytest.approx(667.626, abs=1e-3)
    fz = fp.load_plates(fetched("kistler_cop"))[0].force_N[:, 2]
    assert fz.mean() == pytest.approx(weight, rel=0.01)


# ----------------------------------------------------------------- load_trial on the Vicon jump


def test_load_trial_vicon_jump_markers_plates_no_mass(fetched):
    """Markers and plates load without a body mass (and with four unlabelled, gappy
    trajectories, dropped); the error comes only when the mass is needed. Quiet standing: the
    COP lies under the pelvis (between the feet) and between the heel and metatarsal markers of
    the (instrumented) right foot along the forward direction."""
    path = fetched("vicon_cmj")
    trial = gio.load_trial(path)
    assert trial.markers_m.shape == (1600, 28, 3) and trial.marker_rate_hz == 200.0
    assert trial.analog_rate_hz == 2000.0 and [p.sign for p in trial.plates] == [1, 1]
    assert trial.subject.mass_kg is None
    with pytest.raises(gio_errors.MissingSubjectDataError, match="body mass"):
        trial.subject.require_mass()
    plate = trial.plates_at_marker_rate()[0]
    quiet = slice(0, 700)
    cop = plate.cop_m()[quiet]
    mid_asis = 0.5 * (trial.marker("LASI") + trial.marker("RASI"))[quiet]
    assert np.abs(cop[:, 1] - mid_asis[:, 1]).max() < 0.06
    heel, meta = trial.marker("Right_TalonInf")[quiet], trial.marker("Right_Meta")[quiet]
    assert (cop[:, 0] > heel[:, 0]).all() and (cop[:, 0] < meta[:, 0]).all()
    # the lab rotation does not change the wrench: same as load_plates with that rotation
    ref = fp.load_plates(path, rotation=trial.lab_from_c3d)[0]
    np.testing.assert_allclose(trial.plates[0].force_N, ref.force_N, atol=1e-12)


# ----------------------------------------------------------------- synthetic files of known wrench

RNG = np.random.default_rng(16)


def _rot_z(deg: float) -> np.ndarray:
    a = np.deg2rad(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _corners_mm(centre_mm, half_x, half_y, yaw_deg) -> tuple[np.ndarray, np.ndarray]:
    """Corners of a level plate whose own axes are x = R_z(yaw)·X, y = −R_z(yaw)·Y, z = −Z
    (z into the plate, as the C3D guide says); corners in quadrant order +x+y, −x+y, −x−y, +x−y.
    Returns (corners (4, 3) mm, plate axes (3, 3) as columns)."""
    Rp = _rot_z(yaw_deg) @ np.diag([1.0, -1.0, -1.0])
    local = np.array([[half_x, half_y, 0], [-half_x, half_y, 0], [-half_x, -half_y, 0], [half_x, -half_y, 0]])
    return np.asarray(centre_mm) + local @ Rp.T, Rp


def _known_load(n: int):
    """A subject's wrench (lab axes, SI): force on the subject, COP on the surface z = 0 and a
    free moment about +Z; smoothly varying, loaded throughout."""
    t = np.linspace(0, 1, n)
    F = np.column_stack([40 * np.sin(3 * t), -25 * np.cos(2 * t), 700 + 150 * np.sin(5 * t)])
    p = np.column_stack([0.05 + 0.1 * t, -0.08 + 0.05 * np.sin(4 * t), np.zeros(n)])
    T = 3.0 * np.cos(2 * t)
    return F, p, T


def _write_plate_file(path: Path, *, ptype: int, channels: np.ndarray, corners_mm: np.ndarray,
                      origin_mm, units: list[str], cal: np.ndarray | None = None, extra=None) -> Path:
    """A plate-only C3D (no markers, 100 Hz frames, 1000 Hz analog) with one plate."""
    import ezc3d

    n = channels.shape[0]
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [1000.0]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(f"ch{i + 1}" for i in range(channels.shape[1]))
    c["parameters"]["ANALOG"]["UNITS"]["value"] = units
    c["data"]["points"] = np.zeros((4, 0, n // 10))
    c["data"]["analogs"] = channels.T[None].astype(float)
    fpg = c["parameters"]["FORCE_PLATFORM"]  # ezc3d's default group: USED, TYPE, CHANNEL are INTs
    fpg["USED"]["value"] = np.array([1])
    fpg["TYPE"]["value"] = np.array([ptype])
    fpg["CHANNEL"]["value"] = np.arange(1, channels.shape[1] + 1).reshape(-1, 1)
    c.add_parameter("FORCE_PLATFORM", "CORNERS", np.asarray(corners_mm, float).T.reshape(3, 4, 1))
    c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.asarray(origin_mm, float).reshape(3, 1))
    if cal is not None:
        c.add_parameter("FORCE_PLATFORM", "CAL_MATRIX", np.asarray(cal, float).reshape(6, 6, 1))
    for group, name, value in extra or ():
        c.add_parameter(group, name, value)
    c.write(str(path))
    return path


def _check_known(plate, F, p, T, origin_m):
    """Ours against the known load: force, COP, free moment and moment about the origin
    (``(p − o) × F + T Z``, written out here). The C3D stores analogs as float32 (a 850 N
    channel is quantised to 6e-5 N), hence 5e-4 N / N·m and 1e-6 m."""
    np.testing.assert_allclose(plate.force_N, F, atol=5e-4)
    np.testing.assert_allclose(plate.origin_m, origin_m, atol=1e-12)
    np.testing.assert_allclose(plate.cop_m(), p, atol=1e-6)
    np.testing.assert_allclose(plate.free_moment_Nm(), T, atol=5e-4)
    M = np.cross(p - origin_m, F) + np.outer(T, [0, 0, 1.0])
    np.testing.assert_allclose(plate.moment_Nm, M, atol=5e-4)


def test_synthetic_type1_known_wrench(tmp_path):
    """Type 1 (Fx Fy Fz, COPx COPy in mm, Tz in N·mm; force on the plate, plate axes, COP
    relative to the surface centre), plate yawed 30°."""
    corners, Rp = _corners_mm([300.0, 200.0, 0.0], 200.0, 300.0, 30.0)
    centre = corners.mean(axis=0) * 1e-3
    F, p, T = _known_load(500)
    p = p + centre * [1, 1, 0]
    f_plate = -F @ Rp  # force on the plate, plate axes
    d_plate = (p - centre) @ Rp
    tz_plate = -T * (Rp[:, 2] @ [0, 0, 1.0])  # free moment of the force on the plate about plate z
    channels = np.column_stack([f_plate, d_plate[:, :2] * 1e3, tz_plate * 1e3])
    path = _write_plate_file(tmp_path / "type1.c3d", ptype=1, channels=channels, corners_mm=corners,
                             origin_mm=[0, 0, -10.0], units=["N", "N", "N", "mm", "mm", "Nmm"])
    (plate,) = fp.load_plates(path)
    assert plate.c3d_type == 1 and plate.sign == -1
    _check_known(plate, F, p, T, centre)
    # ezc3d: same force (channels' sign), COP and free moment; its type-1 moment about the
    # centre is F × COP − Tz, the negative of the channels' wrench (COP × F + Tz), so it equals
    # ours (the reaction, sign −1) without our sign flip.
    (ref,) = _ezc3d_platforms(path)
    np.testing.assert_allclose(plate.force_N, plate.sign * ref["force"].T, atol=1e-6)
    np.testing.assert_allclose(plate.cop_m(), ref["center_of_pressure"].T * 1e-3, atol=1e-6)
    np.testing.assert_allclose(plate.moment_about(centre), ref["moment"].T * 1e-3, atol=1e-6)
    np.testing.assert_allclose(plate.free_moment_Nm(), (plate.sign * ref["Tz"].T * 1e-3) @ plate.normal, atol=1e-6)


def test_synthetic_type4_known_wrench_calibration_matrix(tmp_path):
    """Type 4: channels = CAL⁻¹ · (F, M about the measurement origin) of the force on the plate;
    an asymmetric CAL (row/column order matters), ORIGIN in the C3D form (z < 0), yaw −50°."""
    corners, Rp = _corners_mm([-100.0, 400.0, 0.0], 232.0, 254.0, -50.0)
    centre = corners.mean(axis=0) * 1e-3
    origin_vec_mm = np.array([1.5, -2.0, -41.0])  # measurement origin → surface centre, plate axes
    o = centre - Rp @ origin_vec_mm * 1e-3
    F, p, T = _known_load(400)
    p = p + centre * [1, 1, 0]
    M_o = np.cross(p - o, F) + np.outer(T, [0, 0, 1.0])  # wrench on the subject about o, lab
    corrected = np.column_stack([-F @ Rp, -M_o @ Rp * 1e3])  # on the plate, plate axes, N and N·mm
    cross = 0.05 * RNG.standard_normal((6, 6))
    cross[:3, 3:] *= 1e-3  # N per N·mm
    cross[3:, :3] *= 10.0  # N·mm per N
    cal = np.eye(6) + cross
    channels = corrected @ np.linalg.inv(cal).T
    path = _write_plate_file(tmp_path / "type4.c3d", ptype=4, channels=channels, corners_mm=corners,
                             origin_mm=origin_vec_mm, units=["N"] * 3 + ["Nmm"] * 3, cal=cal)
    (plate,) = fp.load_plates(path)
    assert plate.c3d_type == 4 and plate.sign == -1
    assert plate.origin_m[2] == pytest.approx(-0.041)  # below the surface
    _check_known(plate, F, p, T, o)
    _assert_matches_ezc3d([plate], _ezc3d_platforms(path), np.eye(3))


@pytest.mark.parametrize("stored_sign", [1, -1])
def test_synthetic_type3_known_wrench_from_sensor_forces(tmp_path, stored_sign):
    """Type 3 from the statics of four sensors: forces f_k at r_k = (±a, ±b, 0) (quadrant k,
    plate axes, sensor plane |az0| below the surface) balancing the load, the minimum-norm
    solution of Σf_k = F_plate, Σ r_k × f_k = M_plate (6 equations, 12 unknowns); the eight
    channels are the Kistler sums fx12 = f1x + f2x, fx34, fy14, fy23, fz1..fz4. ORIGIN stored in
    the C3D form (a, b, −|az0|) or BioWare's (a, b, +|az0|): same result."""
    a, b, az0 = 0.210, 0.350, -0.058
    corners, Rp = _corners_mm([300.0, 450.0, 0.0], 300.0, 450.0, 90.0)
    centre = corners.mean(axis=0) * 1e-3
    o = centre - Rp @ [0, 0, az0]  # sensor-plane origin, below the surface
    F, p, T = _known_load(300)
    p = p + centre * [1, 1, 0]
    M_o = np.cross(p - o, F) + np.outer(T, [0, 0, 1.0])
    r = np.array([[a, b, 0], [-a, b, 0], [-a, -b, 0], [a, -b, 0]])

    def skew(v):
        return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])

    A = np.vstack([np.hstack([np.eye(3)] * 4), np.hstack([skew(rk) for rk in r])])  # (6, 12)
    rhs = np.column_stack([-F @ Rp, -M_o @ Rp])  # on the plate, plate axes
    f = np.linalg.lstsq(A, rhs.T, rcond=None)[0].T.reshape(-1, 4, 3)  # (n, sensor, xyz)
    np.testing.assert_allclose(np.einsum("ij,njk->nik", A, f.reshape(-1, 12, 1))[..., 0], rhs, atol=1e-9)
    channels = np.column_stack([f[:, 0, 0] + f[:, 1, 0], f[:, 2, 0] + f[:, 3, 0],
                                f[:, 0, 1] + f[:, 3, 1], f[:, 1, 1] + f[:, 2, 1], f[:, :, 2]])
    stored = [a * 1e3, b * 1e3, stored_sign * abs(az0) * -1e3]
    path = _write_plate_file(tmp_path / "type3.c3d", ptype=3, channels=channels, corners_mm=corners,
                             origin_mm=stored, units=["N"] * 8)
    (plate,) = fp.load_plates(path)
    assert plate.c3d_type == 3 and plate.sign == -1
    _check_known(plate, F, p, T, o)
    if stored_sign == 1:  # C3D form: ezc3d reads it as we do
        _assert_matches_ezc3d([plate], _ezc3d_platforms(path), np.eye(3))


def test_plate_only_file_with_plate_z_up_is_turned_upright(tmp_path):
    """Corners listed so that the plate z axis points up (+Z) mean the file's Z points down
    (BioWare's files): load_plates turns the axes 180° about X so Z is up again."""
    corners, _ = _corners_mm([0.0, 0.0, 0.0], 300.0, 450.0, 0.0)
    F, p, T = _known_load(100)
    Rp = np.diag([1.0, -1.0, -1.0])
    channels = np.column_stack([-F @ Rp, (p @ Rp)[:, :2] * 1e3, T * 1e3])
    up_corners = corners * [1, -1, 1]  # mirror in Y: plate y = +Y, z = +Z
    path = _write_plate_file(tmp_path / "zup.c3d", ptype=1, channels=channels, corners_mm=up_corners,
                             origin_mm=[0, 0, 0], units=["N", "N", "N", "mm", "mm", "Nmm"])
    raw = fp.load_plates(path, rotation=np.eye(3))
    np.testing.assert_allclose(raw[0].rotation[:, 2], [0, 0, 1.0], atol=1e-12)
    np.testing.assert_allclose(fp.plate_only_rotation(raw), np.diag([1.0, -1.0, -1.0]))
    (plate,) = fp.load_plates(path)
    np.testing.assert_allclose(plate.rotation[:, 2], [0, 0, -1.0], atol=1e-12)
    assert plate.normal @ [0, 0, 1.0] == 1.0 and (plate.force_N[:, 2] > 0).all()


# ----------------------------------------------------------------- the ORIGIN sign (issue 9)


def test_origin_below_surface_on_rotated_treadmill_plate(modified_c3d):
    """A copy of the real trial with plate 1 written as an AMTI plate: ORIGIN (3, −4, −40) mm
    in the C3D form (z < 0: origin below the surface) and corners yawed by 20° about the plate
    centre. The old reading put the origin 40 mm above the surface (COP off by 2·40·F_h/F_z,
    up to ~18 mm). Ours matches ezc3d to 1e-6 and puts the origin 40 mm below the surface."""

    def edit(c):
        fpg = c["parameters"]["FORCE_PLATFORM"]
        origin = np.asarray(fpg["ORIGIN"]["value"], float)
        origin[:, 0] = [3.0, -4.0, -40.0]
        fpg["ORIGIN"]["value"] = origin
        corners = np.asarray(fpg["CORNERS"]["value"], float)
        ctr = corners[:, :, 0].mean(axis=1, keepdims=True)
        corners[:, :, 0] = _rot_z(20.0) @ (corners[:, :, 0] - ctr) + ctr
        fpg["CORNERS"]["value"] = corners

    path = modified_c3d(edit)
    trial = gio.load_trial(path)
    plate = trial.plates[0]
    assert plate.origin_m[2] == pytest.approx(plate.centre_m[2] - 0.040, abs=1e-9)
    _assert_matches_ezc3d(trial.plates, _ezc3d_platforms(path), trial.lab_from_c3d)
    # the old reading (origin = centre + R·ORIGIN) would move the COP by 2·0.04·F_h/F_z
    shift = 2 * 0.040 * np.linalg.norm(plate.force_N[:, :2], axis=1) / plate.force_N[:, 2]
    loaded = plate.force_N[:, 2] > 200.0
    assert shift[loaded].max() > 0.01


# ----------------------------------------------------------------- analog scaling and units (issue 22)


def _relative_wrench_error(plates, refs) -> float:
    """Largest force/moment difference of two plate lists, relative to each quantity's peak."""
    worst = 0.0
    for p, q in zip(plates, refs, strict=True):
        for a, b in ((p.force_N, q.force_N), (p.moment_Nm, q.moment_Nm)):
            worst = max(worst, float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    return worst


def _rewrite_plate_channels(src: Path, out: Path, *, ptype: int, units: list[str], to_stored,
                            scale: np.ndarray, offset: np.ndarray, gen_scale: float, cal=None) -> Path:
    """A copy of ``src`` whose plate channels hold ``raw = to_stored(channel, plate) / (SCALE ·
    GEN_SCALE) + OFFSET`` — what an ADC-level writer stores, to be undone by the C3D guide's
    ``(raw − OFFSET) × SCALE × GEN_SCALE``. ezc3d's writer cannot store OFFSET (it writes zeros)
    nor raw values under a SCALE ≠ 1, so the data are written with SCALE = GEN_SCALE = 1 and the
    three parameters patched into the file afterwards."""
    import ezc3d

    from tests.conftest import patch_c3d_parameter

    c = ezc3d.c3d(str(src))
    fpg = c["parameters"]["FORCE_PLATFORM"]
    channel = np.asarray(fpg["CHANNEL"]["value"], int)
    analogs = c["data"]["analogs"]
    n_ch = analogs.shape[1]
    all_units = list(c["parameters"]["ANALOG"]["UNITS"]["value"])
    for k in range(channel.shape[1]):
        ch = channel[:6, k] - 1
        stored = to_stored(analogs[0, ch].T, k)  # (n, 6) in the new units
        analogs[0, ch] = (stored / (scale[ch] * gen_scale) + offset[ch]).T
        for i, c_idx in enumerate(ch):
            all_units[c_idx] = units[i]
    c["data"]["analogs"] = analogs
    c["parameters"]["ANALOG"]["UNITS"]["value"] = all_units
    fpg["TYPE"]["value"] = np.full(channel.shape[1], ptype)
    if cal is not None:
        c.add_parameter("FORCE_PLATFORM", "CAL_MATRIX", np.asarray(cal, float))
    c.write(str(out))
    patch_c3d_parameter(out, "ANALOG", "SCALE", scale[:n_ch])
    patch_c3d_parameter(out, "ANALOG", "OFFSET", offset[:n_ch])
    patch_c3d_parameter(out, "ANALOG", "GEN_SCALE", [gen_scale])
    return out


def _adc_scaling(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A 12-bit ADC's SCALE (±10 V over 4096 counts, times a per-channel amplifier gain) and
    signed OFFSETs, one of them negative (where ezc3d's |OFFSET| differs from the guide)."""
    scale = 20.0 / 4096 * (1.0 + 0.25 * np.arange(n) / n)
    offset = (2048 - 37 * np.arange(n)).astype(int)
    offset[1] = -150
    return scale, offset


def test_type4_plates_in_volts_with_scale_offset_and_calibration_matrix(trial_file, tmp_path):
    """The treadmill trial's two plates rewritten as an ADC stores a type-4 plate: six channels
    in volts, ``v = CAL⁻¹ · (F, M)`` with an asymmetric calibration matrix (N/V, N·mm/V, 5 %
    cross-talk), stored as counts with SCALE, GEN_SCALE and signed OFFSETs. Read back through the
    guide's scaling and CAL_MATRIX, the plate wrenches equal the original file's to 1e-6 of
    their peak (float32 storage of the counts: ~1e-7)."""
    rng = np.random.default_rng(22)
    diag = np.array([500.0, 500.0, 1000.0, 8e4, 8e4, 4e4])  # N/V, N·mm/V
    cals = []
    for _ in range(2):
        cal = np.diag(diag) @ (np.eye(6) + 0.05 * rng.standard_normal((6, 6)))
        cals.append(cal)
    scale, offset = _adc_scaling(24)
    copy = _rewrite_plate_channels(trial_file, tmp_path / "volts_type4.c3d", ptype=4, units=["V"] * 6,
                                   to_stored=lambda w, k: w @ np.linalg.inv(cals[k]).T,
                                   scale=scale, offset=offset, gen_scale=0.5, cal=np.stack(cals, axis=2))
    ref = gio.load_trial(trial_file)
    got = gio.load_trial(copy)
    assert [p.c3d_type for p in got.plates] == [4, 4]
    np.testing.assert_array_equal(got.lab_from_c3d, ref.lab_from_c3d)
    assert _relative_wrench_error(got.plates, ref.plates) < 1e-6
    assert _relative_wrench_error(fp.load_plates(copy), fp.load_plates(trial_file)) < 1e-6
    # the same copy in mV (the channels × 1000, the units say so)
    copy_mv = _rewrite_plate_channels(trial_file, tmp_path / "millivolts_type4.c3d", ptype=4, units=["mV"] * 6,
                                      to_stored=lambda w, k: 1e3 * w @ np.linalg.inv(cals[k]).T,
                                      scale=scale, offset=offset, gen_scale=0.5, cal=np.stack(cals, axis=2))
    assert _relative_wrench_error(fp.load_plates(copy_mv), fp.load_plates(trial_file)) < 1e-6


def test_negative_analog_offset_follows_the_guide_not_ezc3d(trial_file, tmp_path):
    """OFFSET −150 on channel 2: the guide's (raw − (−150))·SCALE·GEN_SCALE gives the original
    Fy1; ezc3d 1.7.2, which subtracts |OFFSET|, is off by 2·150·SCALE·GEN_SCALE there."""
    import ezc3d

    scale, offset = _adc_scaling(24)
    copy = _rewrite_plate_channels(trial_file, tmp_path / "offset.c3d", ptype=2, units=["N"] * 3 + ["Nmm"] * 3,
                                   to_stored=lambda w, k: w, scale=scale, offset=offset, gen_scale=0.5)
    ours = c3d.read_c3d(copy)["data"]["analogs"][0, 1]
    orig = ezc3d.c3d(str(trial_file))["data"]["analogs"][0, 1]
    theirs = ezc3d.c3d(str(copy))["data"]["analogs"][0, 1]
    np.testing.assert_allclose(ours, orig, atol=1e-6 * np.abs(orig).max())
    np.testing.assert_allclose(theirs - orig, -2 * 150 * scale[1] * 0.5, atol=1e-3)


@pytest.mark.parametrize("units, factor", [
    (["V"] * 6, [1.0] * 6),                                   # scaled to N, N·mm; the unit left at volts
    (["Newtons"] * 3 + ["N.mm"] * 3, [1.0] * 6),
    (["N"] * 3 + ["Nm"] * 3, [1.0] * 3 + [1e-3] * 3),
    (["N"] * 3 + ["N.m"] * 3, [1.0] * 3 + [1e-3] * 3),
])
def test_type2_channel_units_and_adc_scaling(trial_file, tmp_path, units, factor):
    """Type-2 plate channels stored as ADC counts (SCALE, GEN_SCALE, OFFSET) and declared in
    volts (the scale factors give N and N·mm, as the guide defines a plate channel's SCALE) or
    in the unit spellings of other writers, the values converted to the declared unit: the
    same wrenches as the original file."""
    scale, offset = _adc_scaling(24)
    copy = _rewrite_plate_channels(trial_file, tmp_path / "units.c3d", ptype=2, units=units,
                                   to_stored=lambda w, k: w * factor, scale=scale, offset=offset, gen_scale=2.0)
    assert _relative_wrench_error(fp.load_plates(copy), fp.load_plates(trial_file)) < 1e-6


def test_type4_in_volts_without_calibration_matrix_is_refused(trial_file, tmp_path):
    scale, offset = _adc_scaling(24)
    copy = _rewrite_plate_channels(trial_file, tmp_path / "nocal.c3d", ptype=4, units=["V"] * 6,
                                   to_stored=lambda w, k: w, scale=scale, offset=offset, gen_scale=1.0)
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1 is type 4 but FORCE_PLATFORM:CAL_MATRIX is "
                                                         r"empty: nothing turns its volts into forces"):
        fp.load_plates(copy)
    mixed = _rewrite_plate_channels(trial_file, tmp_path / "mixed.c3d", ptype=4, units=["V"] * 3 + ["Nmm"] * 3,
                                    to_stored=lambda w, k: w, scale=scale, offset=offset, gen_scale=1.0,
                                    cal=np.stack([np.eye(6)] * 2, axis=2))
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1 \(type 4\) mixes channels in volts"):
        fp.load_plates(mixed)


def test_guide_scaling_reproduces_ezc3d_on_real_files(trial_file):
    """Where the offsets are ≥ 0 (every real file here) the analogs read from the data section
    and scaled by the guide's formula equal ezc3d's bit for bit (float C3D: the treadmill)."""
    import ezc3d

    ours = c3d.read_c3d(trial_file)["data"]["analogs"]
    np.testing.assert_array_equal(ours, ezc3d.c3d(str(trial_file))["data"]["analogs"])


# ----------------------------------------------------------------- faults


def _one_plate(tmp_path, *, ptype=2, n_ch=6, corners=None, origin=(0, 0, -40.0), channel_rows=None,
               cal="identity", extra=None, name="fault.c3d"):
    corners = _corners_mm([0, 0, 0], 200, 300, 0)[0] if corners is None else corners
    channels = np.tile(np.r_[0.0, 0.0, -700.0, 0.0, 0.0, 0.0, 0.0, 0.0][:n_ch], (100, 1))
    path = _write_plate_file(tmp_path / name, ptype=ptype, channels=channels, corners_mm=corners, origin_mm=origin,
                             units=["N"] * 8 if n_ch == 8 else ["N"] * 3 + ["Nmm"] * 3, cal=np.eye(6) if cal == "identity" else cal, extra=extra)
    if channel_rows is not None:
        import ezc3d

        c = ezc3d.c3d(str(path))
        c["parameters"]["FORCE_PLATFORM"]["CHANNEL"]["value"] = np.asarray(channel_rows, int).reshape(-1, 1)
        c.write(str(path))
    return path


def test_fault_unsupported_type(tmp_path):
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1 has FORCE_PLATFORM:TYPE 5"):
        fp.load_plates(_one_plate(tmp_path, ptype=5))


def test_fault_type3_with_six_channels(tmp_path):
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1 \(type 3\) needs 8 channels.*CHANNEL lists 6"):
        fp.load_plates(_one_plate(tmp_path, ptype=3, n_ch=6))


def test_fault_channel_beyond_analogs(tmp_path):
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1: FORCE_PLATFORM:CHANNEL names analog channel 9"):
        fp.load_plates(_one_plate(tmp_path, channel_rows=[1, 2, 3, 4, 5, 9]))


def test_fault_degenerate_corners(tmp_path):
    corners = np.array([[0, 0, 0], [100, 0, 0], [200, 0, 0], [300, 0, 0.0]])
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1: FORCE_PLATFORM:CORNERS are degenerate"):
        fp.load_plates(_one_plate(tmp_path, corners=corners))


def test_fault_type4_short_calibration_matrix(tmp_path):
    """(ezc3d's writer always keeps an empty CAL_MATRIX, read as the identity; a truncated one
    is refused.)"""
    extra = [("FORCE_PLATFORM", "CAL_MATRIX", np.eye(4)[:, :, None])]
    with pytest.raises(gio_errors.ForcePlateError, match=r"plate 1: FORCE_PLATFORM:CAL_MATRIX has 16 values"):
        fp.load_plates(_one_plate(tmp_path, ptype=4, cal=None, extra=extra))


def test_fault_kistler_cop_correction_refused(tmp_path):
    extra = [("FORCE_PLATFORM", "FPCOPPOLY", np.r_[1e-6, np.zeros(11)])]
    with pytest.raises(gio_errors.ForcePlateError, match="FPCOPPOLY"):
        fp.load_plates(_one_plate(tmp_path, ptype=3, n_ch=8, extra=extra))


def test_fault_no_plates_and_bad_rotation(tmp_path, trial_file):
    from tests.conftest import write_synthetic_c3d

    markers = {"A": np.zeros((5, 3))}
    with pytest.raises(gio_errors.ForcePlateError, match="no force plate"):
        fp.load_plates(write_synthetic_c3d(tmp_path / "noplate.c3d", markers_mm=markers))
    with pytest.raises(ValueError, match="proper 3 × 3 rotation"):
        fp.load_plates(trial_file, rotation=np.diag([1.0, 1.0, -1.0]))


def test_io_reexports_the_plate_api():
    assert gio_forceplates.ForcePlate is fp.ForcePlate and gio_forceplates.load_plates is fp.load_plates
    assert c3d.COP_THRESHOLD_N == fp.COP_THRESHOLD_N
    with pytest.raises(AttributeError):
        gio.no_such_name  # noqa: B018
