"""gaitlib.kinetics.pipeline on the real trial: the chain's claims checked against independent truth."""

from dataclasses import replace

import numpy as np
import pytest

from gaitlib.kinetics import plate_agreement, plates as P_plates, pipeline as P
from gaitlib.studies import pig as P_pig
from gaitlib.motion import events as P_events
from gaitlib.studies.pig import PIG_SAGITTAL


def test_cfp_foot_wrenches_leave_no_root_wrench(trial_ida):
    """Dynamic consistency: with the CFP wrenches on the feet the pelvis needs nothing else."""
    tau = trial_ida.torques["cfp"]
    defined = np.isfinite(tau).all(axis=1)
    assert defined.sum() > 800
    assert np.abs(tau[defined, :6]).max() < 1e-8


def test_raw_plates_do_leave_a_root_wrench(trial_ida):
    """The same with the measured plates is not consistent (the residual the thesis removes)."""
    from gaitlib.kinetics.inverse_dynamics import joint_torques

    tau = joint_torques(trial_ida.model, trial_ida.motion, trial_ida.plates)
    assert np.sqrt(np.nanmean(tau[:, 2] ** 2)) > 5.0  # N, vertical residual


def test_ida_total_matches_newton_for_the_centre_of_mass(trial_ida):
    """G̃'s force is m (a_G − g) computed independently from the COM acceleration."""
    import pinocchio as pin

    m = trial_ida.model
    d = m.createData()
    mo = trial_ida.motion
    k = np.arange(0, len(mo.t_s), 97)
    for i in k:
        pin.centerOfMass(m, d, mo.q[i], mo.v[i], mo.a[i])
        expected = pin.computeTotalMass(m) * (d.acom[0] - m.gravity.linear)
        np.testing.assert_allclose(trial_ida.ida.total.force_N[i], expected, atol=1e-9)


def test_total_wrench_agrees_with_plates_like_the_thesis(trial_ida):
    """Single-support RMSE of the kinematic total wrench vs the plate sum: same order as the
    thesis (Fz 24.1 N, My 14.9 N·m, Mz 3.2 N·m for an 85 kg subject)."""
    tab = plate_agreement.total_wrench_table(trial_ida)
    ss = tab["single_support"]
    assert len(tab["per_stride"]) == 10
    assert ss["Fz"]["mean"] < 30.0 and ss["My"]["mean"] < 20.0 and ss["Mz"]["mean"] < 5.0


def test_cfp_beats_sta_on_most_components(trial_ida):
    tab = plate_agreement.sharing_rmse_table(trial_ida)
    assert tab["cfp"]["n_double_supports"] >= 5
    wins = sum(tab["cfp"][role][c] < tab["sta"][role][c] for role in ("trailing", "leading") for c in plate_agreement.COMPONENTS)
    assert wins >= 10  # of 12


def test_pig_conventions_give_positive_correlation(trial_ida):
    """With the sign conventions of gaitlib.studies.pig, our bottom-up moments correlate positively
    with Plug-in-Gait's at every joint (a wrong sign would make r negative)."""
    cmp = P_pig.pig_comparison(trial_ida)
    for joint in PIG_SAGITTAL:
        assert cmp["bottom_up_plates"][joint]["r"] > 0.5
    assert cmp["ours"]["ankle"]["r"] > 0.9


def test_no_plates_refuses_cfp_and_allows_sta(trial):
    """STA as the thesis has it (no support clamp) adds up to G̃: no root wrench."""
    with pytest.raises(P_plates.NoPlatesError, match="only STA"):
        P.run_ida(replace(trial, plates=()))
    res = P.run_ida(replace(trial, plates=()), methods=("sta",), support_clamp=False)
    assert np.nanmax(np.abs(res.torques["sta"][:, :6])) < 1e-8
    assert res.support is None and res.sharing["sta"].cop_clamped is None


@pytest.fixture(scope="module")
def clamped_ida(trial):
    """The chain with its default support clamp (CFP and STA)."""
    return P.run_ida(trial, methods=("cfp", "sta"))


def _cop_on_floor(w) -> np.ndarray:
    """COP on z = 0 by hand from the moment about the lab origin: x = −M_y/F_z, y = M_x/F_z."""
    m = w.at(np.zeros(3)).moment_Nm
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.column_stack([-m[:, 1], m[:, 0]]) / w.force_N[:, 2:3]


def _outside_mm(res, side: str, cop: np.ndarray) -> np.ndarray:
    """Distance (mm) of each COP from the foot's heel–toe segment beyond the support's half-width,
    recomputed from the trial's own heel and toe markers."""
    heel_label, toe_label = res.protocol.feet[side]
    h, t = res.trial.marker(heel_label)[:, :2], res.trial.marker(toe_label)[:, :2]
    seg = t - h
    a = np.clip(np.einsum("ni,ni->n", cop - h, seg) / np.einsum("ni,ni->n", seg, seg), 0.0, 1.0)
    dist = np.linalg.norm(cop - (h + a[:, None] * seg), axis=1)
    return 1000 * (dist - res.support[side].half_width_m)


def test_support_clamp_keeps_sta_cops_in_the_feet_and_leaves_cfp_alone(trial_ida, clamped_ida):
    """Default chain: every loaded STA foot's COP lies within the half-width of its heel–toe
    segment (unclamped, some lie decimetres out); forces are STA's own; the root is left with
    a pure moment, the residual of the clamp. CFP (measured plates) is not touched."""
    res, ref = clamped_ida, trial_ida
    assert res.sharing["cfp"].cop_clamped is None
    np.testing.assert_array_equal(res.torques["cfp"], ref.torques["cfp"])
    sh, sh0 = res.sharing["sta"], ref.sharing["sta"]
    for side in ("left", "right"):
        w, w0 = sh.feet[side], sh0.feet[side]
        np.testing.assert_array_equal(w.force_N, w0.force_N)
        loaded = w.force_N[:, 2] > 20.0
        assert loaded.sum() > 600
        assert _outside_mm(res, side, _cop_on_floor(w))[loaded].max() < 1e-6
        assert _outside_mm(res, side, _cop_on_floor(w0))[loaded].max() > 50.0
        flags = sh.cop_clamped[side]
        assert 0.05 < flags[loaded].mean() < 0.5
        np.testing.assert_array_equal(w.moment_Nm[~flags], w0.moment_Nm[~flags])
    tau = res.torques["sta"]
    ok = np.isfinite(tau).all(axis=1)
    resid = sh.residual(res.ground_total())
    assert np.abs(tau[ok, :3]).max() < 1e-8 and np.abs(resid.force_N[ok]).max() < 1e-8
    np.testing.assert_allclose(np.linalg.norm(tau[ok, 3:6], axis=1), np.linalg.norm(resid.moment_Nm[ok], axis=1),
                               atol=1e-8)
    assert np.linalg.norm(resid.moment_Nm[ok], axis=1).max() > 10.0


def test_add_sharing_and_resampling_follow_the_clamp(trial_ida, clamped_ida):
    """add_sharing clamps as run_ida did (or not); resample_ida at the frame times gives the
    clamped STA feet of run_ida again."""
    assert P.add_sharing(clamped_ida, "sta_as_printed").sharing["sta_as_printed"].cop_clamped is not None
    assert P.add_sharing(trial_ida, "sta_as_printed").sharing["sta_as_printed"].cop_clamped is None
    r = P.resample_ida(clamped_ida, clamped_ida.motion.t_s, methods=("sta",))
    for side in ("left", "right"):
        a, b = r.sharing["sta"], clamped_ida.sharing["sta"]
        np.testing.assert_array_equal(a.cop_clamped[side], b.cop_clamped[side])
        np.testing.assert_allclose(a.feet[side].vector, b.feet[side].vector, atol=1e-9)


@pytest.fixture(scope="module")
def fullbody_sta(fullbody_trial):
    """The full-body walk of chapter 02b (foot-velocity events), STA with the default clamp."""
    walk = replace(fullbody_trial, events=tuple(P_events.detect_events_foot_velocity(fullbody_trial)))
    return P.run_ida(walk, methods=("sta",))


def test_support_clamp_brings_full_body_sagittal_moments_into_range(fullbody_sta):
    """Kinematics-only STA on the Plug-in-Gait walk: without the clamp the ankle reaches
    > 3 N·m/kg (walking peaks are about 1.5); with it, hip, knee and ankle stay within 2.5 N·m/kg."""
    from gaitlib.kinetics.inverse_dynamics import joint_torques
    from gaitlib.kinetics.sharing import share_trial

    res = fullbody_sta
    mass = res.trial.subject.mass_kg
    after = P_pig.our_sagittal(res.model, res.torques["sta"])
    free = share_trial(res.ida, res.motion, res.model, {}, res.phases, method="sta")
    before = P_pig.our_sagittal(res.model, joint_torques(res.model, res.motion, free.feet,
                                                          motion_torques=res.ida.tau_tilde))
    assert max(np.nanmax(np.abs(before[("ankle", s)])) for s in ("left", "right")) / mass > 3.0
    for key, v in after.items():
        assert np.nanmax(np.abs(v)) / mass <= 2.5, key
    assert all(0 < f.sum() < len(f) for f in res.sharing["sta"].cop_clamped.values())


def test_resampled_ida_at_1ms_matches_the_frames_and_stays_consistent(trial_ida):
    """Re-evaluated on a 1 ms grid, the chain reproduces the 100 Hz values at coinciding
    instants and CFP still leaves no root wrench."""
    t = np.round(np.arange(1.0, 2.2, 0.001), 6)
    r = P.resample_ida(trial_ida, t, methods=("cfp",))
    k_frames = np.searchsorted(trial_ida.motion.t_s, t[::10])
    np.testing.assert_allclose(r.ida.total.force_N[::10], trial_ida.ida.total.force_N[k_frames], atol=1e-6)
    tau = r.torques["cfp"]
    ok = np.isfinite(tau).all(axis=1)
    assert ok.sum() > 1000 and np.abs(tau[ok, :6]).max() < 1e-8


def test_refined_events_sit_on_the_plate_threshold(trial):
    """Matched events move onto the 20 N crossing of their foot's plate; the others move by
    the median offset of their kind (stored foot offs are early by ~16–25 ms)."""
    from gaitlib.motion import events as E

    refined = P_events.refine_events_with_plates(trial)
    assert len(refined) == len(trial.events)
    feet = {side: k for k, side in E.plate_feet(trial).items()}
    t = trial.analog_time_s
    on_threshold = 0
    for e in refined:
        fz = trial.plates[feet[e.side]].force_N[:, 2]
        i = int(np.searchsorted(t, e.time_s))
        if 0 < i < len(t) and min(fz[i - 1], fz[i]) <= 20.0 <= max(fz[i - 1], fz[i]):
            on_threshold += 1
    assert on_threshold >= 30
    shifts = np.array([r.time_s - e.time_s for r, e in zip(refined, trial.events) if e.kind == "foot_off"])
    assert 0.010 < np.median(shifts) < 0.030


def test_uncertainty_reference_agrees_with_the_3d_ida(trial, trial_ida):
    from gaitlib.studies import uncertainty as U

    cmp = U.reference_vs_3d(U.prepare_study(trial), trial_ida)
    assert all(cmp[k]["r"] > 0.9 for k in ("M1", "M2", "M3"))
    assert cmp["M1"]["rmse_Nm"] < 20.0


def _rmse_by_hand(ref: np.ndarray, est: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((est - ref) ** 2, axis=0))


def _plate_about(plate, point: np.ndarray) -> np.ndarray:
    """[F, M about point] of a plate wrench, by hand: M_B = M_A + (A − B) × F."""
    return np.hstack([plate.force_N, plate.moment_Nm + np.cross(plate.point_m - point, plate.force_N)])


def test_thesis_window_table_against_a_direct_computation(trial_ida):
    """Each window is single → double → single support, and its RMSE equals G̃ against the
    two plates moved by hand to the ground projection of J1."""
    res = trial_ida
    wins = plate_agreement.thesis_windows(res)
    assert len(wins) >= 15 and all((a.kind, b.kind, c.kind) == ("single", "double", "single") for a, b, c in wins)
    assert all(a.end_s == b.start_s and b.end_s == c.start_s for a, b, c in wins)
    tab = plate_agreement.total_wrench_thesis_window(res)
    gp = res.ida.lumbar_m * [1.0, 1.0, 0.0]
    g = np.hstack([res.ida.total.force_N, res.ida.total.moment_Nm + np.cross(res.ida.lumbar_m - gp, res.ida.total.force_N)])
    p = _plate_about(res.plates["left"], gp) + _plate_about(res.plates["right"], gp)
    t = res.motion.t_s
    rows = []
    for a, _, c in wins:
        m = (t >= a.start_s) & (t <= c.end_s)
        rows.append(_rmse_by_hand(p[m], g[m]))
    np.testing.assert_allclose([tab["mean"][c] for c in plate_agreement.COMPONENTS], np.mean(rows, axis=0), rtol=1e-10)
    assert tab["n_windows"] == len(wins)


def test_table_4_1_uses_frames_where_the_stance_foot_is_alone(trial_ida):
    """On the chosen frames the swinging foot's plate carries < 20 N, and the stance foot's plate
    carries (nearly) all of the vertical load; the table equals a direct computation."""
    res = trial_ida
    clean = plate_agreement.clean_single_supports(res)
    assert len(clean) >= 15
    t41 = plate_agreement.table_4_1_rmse(res)
    by_side = {"left": [], "right": []}
    for ph, m in clean:
        swing = "left" if ph.stance == "right" else "right"
        assert np.abs(res.plates[swing].force_N[m, 2]).max() < 20.0
        assert np.all(res.plates[ph.stance].force_N[m, 2] > 200.0)
        ankle = res.ankle_m[ph.stance]
        g = np.hstack([res.ida.total.force_N, res.ida.total.moment_Nm + np.cross(res.ida.lumbar_m - ankle, res.ida.total.force_N)])
        by_side[ph.stance].append(_rmse_by_hand(_plate_about(res.plates[ph.stance], ankle)[m], g[m]))
    for side, rows in by_side.items():
        assert t41["n_phases"][side] == len(rows)
        np.testing.assert_allclose([t41[side][c] for c in plate_agreement.COMPONENTS], np.mean(rows, axis=0), rtol=1e-10)


def test_plate_lag_option_shifts_the_plates_by_one_frame(trial, trial_ida):
    """plate_lag_s = 10 ms = one marker frame: each plate sample is the next frame's of the default run."""
    lagged = P.run_ida(trial, methods=("cfp",), plate_lag_s=0.01)
    for s in ("left", "right"):
        np.testing.assert_allclose(lagged.plates[s].force_N[:-1], trial_ida.plates[s].force_N[1:], atol=1e-9)
    np.testing.assert_array_equal(lagged.motion.q, trial_ida.motion.q)


def test_sta_as_printed_is_registered_and_consistent(trial_ida):
    """The printed STA also adds up to G̃ (no root wrench), but its leading foot pulls on the
    ground in double support while Ren's does not."""
    res = P.add_sharing(trial_ida, "sta_as_printed")
    tau = res.torques["sta_as_printed"]
    ok = np.isfinite(tau).all(axis=1)
    assert np.abs(tau[ok, :6]).max() < 1e-8
    low = {m: min(res.sharing[m].feet[ph.leading].force_N[res.phase_mask(ph), 2].min()
                  for ph in res.sharing[m].shared) for m in ("sta", "sta_as_printed")}
    assert low["sta"] > -1.0 and low["sta_as_printed"] < -100.0


def test_torques_in_lab_project_back_on_our_own_axes(trial_ida):
    """Rotating our lab-frame hip torque onto our own thigh frame's Y axis gives back our_sagittal."""
    import pinocchio as pin

    from gaitlib.studies import pig

    res = trial_ida
    tau = res.torques["cfp"]
    lab = pig.torques_in_lab(res.model, res.motion.q, tau)
    own = pig.our_sagittal(res.model, tau)
    d = res.model.createData()
    j = res.model.getJointId("hip_l")
    for k in np.flatnonzero(np.isfinite(tau).all(axis=1))[::50]:
        pin.forwardKinematics(res.model, d, res.motion.q[k])
        y = d.oMi[j].rotation[:, 1]
        assert lab[("hip", "left")][k] @ y == pytest.approx(own[("hip", "left")][k], abs=1e-9)


def test_pig_like_for_like_comparison(trial_ida):
    """In PiG's frames, against filtered PiG, over clean single supports, our raw-plate moments
    match PiG's closely (r > 0.95 everywhere) — better than in our frames over whole strides."""
    pc = P_pig.pig_comparison(trial_ida)
    ss = pc["single_support"]
    assert ss["n_frames"] > 500
    for j in PIG_SAGITTAL:
        assert ss["raw_plates"][j]["r"] > 0.95
        assert ss["raw_plates"][j]["r"] > pc["bottom_up_plates"][j]["r"]
    assert ss["cfp"]["hip"]["r"] < ss["raw_plates"]["hip"]["r"]


def test_double_support_curves_mirror_the_left_foot(trial_ida):
    """A left foot's Fy, Mx, Mz are negated (reflection in the sagittal plane); Fx, Fz, My and
    every right-foot curve are unchanged."""
    raw = plate_agreement.double_support_curves(trial_ida, role="trailing", mirror_left=False)
    mir = plate_agreement.double_support_curves(trial_ida, role="trailing")
    sides = [ph.trailing for ph in trial_ida.sharing["cfp"].shared
             if all(ph in s.shared for s in trial_ida.sharing.values())]
    assert "left" in sides and "right" in sides
    for a, b, side in zip(raw["plates"], mir["plates"], sides):
        sign = np.array([1, -1, 1, -1, 1, -1]) if side == "left" else np.ones(6)
        np.testing.assert_array_equal(b, a * sign)
