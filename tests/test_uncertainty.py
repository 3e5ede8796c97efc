"""gaitlib.studies.uncertainty and the Bézier functions of gaitlib.motion.signal."""

from __future__ import annotations

import concurrent.futures as cf
import math

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.studies import uncertainty as U
from gaitlib.motion.signal import bernstein_basis, bezier_derivative_coefficients, fit_bezier, fit_bezier_tolerance


# ----------------------------------------------------------------------------- Bézier
def test_bernstein_partition_of_unity():
    u = np.linspace(0, 1, 11)
    assert np.allclose(bernstein_basis(7, u).sum(axis=1), 1.0)


def test_bezier_exact_polynomial_derivatives():
    """x(t) = 1 + 2t − 3t² + 0.5t⁴ on [0.2, 0.7] is a Bézier curve of degree 4: the fit is exact
    and the differenced coefficients (Eq. C.6) give the exact derivatives."""
    t = np.linspace(0.2, 0.7, 101)
    x = 1 + 2 * t - 3 * t**2 + 0.5 * t**4
    c = fit_bezier(t, x, 4)
    assert c.rmse < 1e-12
    assert np.allclose(c.velocity(t), 2 - 6 * t + 2 * t**3, atol=1e-9)
    assert np.allclose(c.acceleration(t), -6 + 6 * t**2, atol=1e-8)
    assert np.allclose(c.derivative(t, 5), 0.0)


def test_bezier_derivatives_vs_finite_differences():
    t = np.linspace(0.0, 0.4, 401)
    c = fit_bezier_tolerance(t, np.sin(9 * t) * np.exp(t), rmse_tolerance=1e-6)
    h = 1e-5
    tt = t[5:-5]
    fd1 = (c.position(tt + h) - c.position(tt - h)) / (2 * h)
    fd2 = (c.position(tt + h) - 2 * c.position(tt) + c.position(tt - h)) / h**2
    assert np.allclose(c.velocity(tt), fd1, atol=1e-6)
    assert np.allclose(c.acceleration(tt), fd2, atol=1e-2)


def test_bezier_derivative_coefficients_formula():
    b = np.array([0.0, 1.0, 3.0, 2.0])
    assert np.allclose(bezier_derivative_coefficients(b), 3 * np.diff(b))
    assert np.allclose(bezier_derivative_coefficients(b, times=2), 2 * np.diff(3 * np.diff(b)))
    assert bezier_derivative_coefficients(b, times=4).size == 0


def test_bezier_tolerance_picks_lowest_order_and_rejects():
    t = np.linspace(0, 1, 201)
    assert fit_bezier_tolerance(t, t**3 - t, rmse_tolerance=1e-10).order == 3
    with pytest.raises(ValueError, match="no Bézier degree"):
        fit_bezier_tolerance(t, np.abs(t - 0.5), rmse_tolerance=1e-12, max_order=5)
    with pytest.raises(ValueError, match="at least"):
        fit_bezier(t[:3], t[:3], 5)


# ------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def study(trial):
    return U.prepare_study(trial)


# ------------------------------------------------------------------------ consistency
def test_projection_satisfies_constraints_and_weights_matter(study):
    L = study.body.lengths_m
    lens = np.linalg.norm(U._segment_vectors(study.points), axis=-1)
    assert np.abs(lens - L).max() < 1e-9
    # a heavily weighted point moves less than with identity weights
    ref_shift = np.linalg.norm(study.points - study.raw_points, axis=-1)
    w1 = study.consistent("W1")
    w1_shift = np.linalg.norm(w1 - study.raw_points, axis=-1)
    hip = U.POINTS.index("hip")
    assert ref_shift[:, hip].mean() < w1_shift[:, hip].mean()


def test_point_weights_rejects_bad_input():
    with pytest.raises(ValueError, match="stance"):
        U.point_weights("W2")
    with pytest.raises(ValueError, match="unknown weighting"):
        U.point_weights("W3")


# ---------------------------------------------------------------------- reference IDA
def test_periods_and_bezier_orders(study):
    assert len(study.periods) == 20
    for m in study.motions:
        assert all(c.rmse <= 1e-4 for c in m.curves)
        assert abs(m.t_s[1] - m.t_s[0] - 1e-3) < 1e-12


def test_reference_ida_matches_rnea_and_bottom_up(study):
    """Stance-rooted RNEA (top-down) and hip-rooted RNEA with the computed ground wrench on the
    stance foot (bottom-up) give the same stance torques, and the bottom-up root residual vanishes."""
    fp = U.force_plate_study(study, errors={})
    assert fp["consistency_Nm"] < 1e-8
    assert fp["root_residual"] < 1e-8


def test_reference_agrees_with_the_plates_at_the_period_edges(study, trial):
    """The driven 2D IDA against the plates, an independent measurement of the same wrench.
    With the 50 ms fitting margin the Bézier end transients put down to −92 N·m on M1 at the
    start of a single support (−116 N·m with the plate-threshold events used before the hybrid
    detector); the 100 ms margin keeps every start within 60 N·m of the plates and the worst
    error < 60 N·m."""
    vs = U.reference_vs_plates(study, trial)
    assert vs["max_abs_My_Nm"] < 60.0
    assert np.abs(vs["start_M1"][:, 0] - vs["start_M1"][:, 1]).max() < 60.0
    assert vs["start_M1"][:, 0].min() > -60.0
    assert vs["rmse"][1] < 25.0  # Fz: N
    old = [U._ida(study.body, U.period_motions(study.body, study.t_s, study.points, study.periods[k:k + 1],
                                               margin_s=0.05)).torques_Nm[0, 0] for k in range(len(study.periods))]
    assert min(old) < -80.0  # the artefact the margin removes
    assert min(old) < vs["start_M1"][:, 0].min() - 25.0


def test_refit_noise_floor_is_small_and_zero_for_the_same_window(study):
    same = U.refit_noise_floor(study, margin_s=study.bezier_margin_s)
    assert np.abs(same["rmse"]).max() < 1e-9
    other = U.refit_noise_floor(study, margin_s=0.15)
    assert 0.0 < other["rmse"][0] < 20.0


# ----------------------------------------------------------------------- perturbations
@pytest.mark.parametrize("family", U.FAMILIES)
def test_renormalisation_and_seeding(study, family):
    eps = U.draw_errors(family, 15, 5, seed=3)
    assert np.array_equal(eps, U.draw_errors(family, 15, 5, seed=3))
    assert not np.array_equal(eps, U.draw_errors(family, 15, 5, seed=4))
    for e in eps:
        b = U.perturb_body(study.body, family, e)
        assert b.total_mass_kg == pytest.approx(study.body.total_mass_kg, rel=1e-12)
        assert b.height_proxy_m == pytest.approx(study.body.height_proxy_m, rel=1e-12)


def test_draw_errors_spread():
    eps = U.draw_errors("mass", 15, 20000, seed=0)
    assert eps.std() == pytest.approx(0.05, rel=0.02)
    with pytest.raises(ValueError, match="unknown BSP family"):
        U.draw_errors("colour", 5, 3)


def test_dynamic_parameters_match_pinocchio(study):
    for side in ("right", "left"):
        model = U.build_stance_model(study.body, side)
        ref = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])
        assert np.allclose(U.dynamic_parameters(study.body, side), ref, atol=1e-14)


@pytest.mark.parametrize("family", ["mass", "com_x", "com_z", "inertia", "length_inertial_only"])
def test_regressor_equals_brute_force(study, family):
    a = U.bsp_study(study, family, 15, n_samples=3, seed=1, method="regressor")
    b = U.bsp_study(study, family, 15, n_samples=3, seed=1, method="brute")
    assert np.allclose(a.rmse, b.rmse, rtol=0, atol=1e-9)
    assert np.allclose(a.max_abs_error_Nm, b.max_abs_error_Nm, rtol=0, atol=1e-9)


def test_regressor_rejects_length(study):
    with pytest.raises(ValueError, match="length"):
        U.bsp_study(study, "length", 5, n_samples=2, method="regressor")


def test_seeded_study_is_reproducible_and_executor_independent(study):
    a = U.bsp_study(study, "length", 10, n_samples=4, seed=7, chunk=2)
    b = U.bsp_study(study, "length", 10, n_samples=4, seed=7, chunk=3, executor=U.InProcessExecutor())
    with cf.ThreadPoolExecutor(2) as ex:
        c = U.bsp_study(study, "length", 10, n_samples=4, seed=7, chunk=1, executor=ex)
    assert np.array_equal(a.rmse, b.rmse) and np.array_equal(a.rmse, c.rmse)


def test_bsp_monte_carlo_on_a_dask_cluster(study, dask_client):
    """The brute-force BSP Monte Carlo through a Dask client's executor (2-worker
    LocalCluster, the executor ``gaitlib batch --scheduler`` uses): same numbers as in this
    process, to the bit."""
    a = U.bsp_study(study, "length", 10, n_samples=4, seed=7, chunk=2)
    b = U.bsp_study(study, "length", 10, n_samples=4, seed=7, chunk=1, executor=dask_client.get_executor(pure=False))
    assert np.array_equal(a.rmse, b.rmse) and np.array_equal(a.max_abs_error_Nm, b.max_abs_error_Nm)
    assert a.rmse.min() > 0


def test_first_order_covariance_close_to_monte_carlo(study):
    r = U.bsp_study(study, "mass", 5, n_samples=400, seed=0)
    mc = np.sqrt((r.rmse**2).mean(axis=0))
    fo = U.first_order_rmse(study, "mass", 5)
    assert np.allclose(fo, mc, rtol=0.15)


# ------------------------------------------------------------------ force-plate physics
def _static_leg(stance: str = "right") -> tuple[U.SagittalBody, U.PeriodMotion]:
    r"""A standing leg at rest (no velocity, no acceleration)::

              hip  o  (z = Ls cosθs + Lt cosθt)
                    \   thigh, Lt, θt
             knee    o
                    /   shank, Ls, θs
            ankle  o----  foot
           ////////////////

    A force error ΔF = (ΔFx, ΔFz) applied at the ankle adds the external moment
    (r_ankle − r_J) × ΔF about a joint J; the joint torque on the part below J must cancel it:
    ΔM_J = −(r_ankle − r_J) × ΔF = z_J ΔFx − x_J ΔFz (J relative to the ankle).  The ankle
    torque does not change; an error ΔMy is cancelled 1:1 at every joint (ΔM_J = −ΔMy).
    """
    body = U.SagittalBody(lengths_m=np.array([0.5, 0.42, 0.40, 0.12, 0.42, 0.40, 0.12]),
                          mass_kg=np.array([30.0, 7.0, 3.0, 1.0, 7.0, 3.0, 1.0]),
                          com_along_m=np.array([0.3, 0.18, 0.17, 0.06, 0.18, 0.17, 0.06]),
                          com_perp_m=np.array([0.01, 0.0, 0.0, 0.02, 0.0, 0.0, 0.02]),
                          inertia_kgm2=np.array([1.5, 0.12, 0.04, 0.004, 0.12, 0.04, 0.004]),
                          foot_offset_rad={"r": 2.0, "l": 2.0})
    q = np.array([[0.1, 0.08, 0.05, 0.25, -0.35, 0.12, 0.2, -0.4, 0.1]])
    z = np.zeros_like(q)
    period = U.SingleSupport(stance, 0.0, 0.001)
    return body, U.PeriodMotion(period, np.array([0.0]), q, z, z, ())


@pytest.mark.parametrize("stance", ["right", "left"])
def test_force_error_lever_arms_static_leg(stance):
    body, mo = _static_leg(stance)
    model = U.build_stance_model(body, stance)
    tau = U.stance_ida(model, mo)
    ref = U.IDAResult(tau[:, 3:] * U._STANCE_SIGN, tau[:, :3], np.zeros(1, int))
    study = U.SagittalStudy(np.zeros(1), np.zeros((1, 8, 2)), np.zeros((1, 8, 2)), body, [mo.period], [mo], ref)
    th = np.cumsum(mo.q[0, 2:])  # absolute angles: foot, shank, thigh, …
    Ls, Lt = body.lengths_m[2], body.lengths_m[1]
    knee = np.array([Ls * math.sin(th[1]), Ls * math.cos(th[1])])  # relative to the ankle
    hip = knee + [Lt * math.sin(th[2]), Lt * math.cos(th[2])]
    fx, fz, my = 3.0, -7.0, 2.0
    base = U._bottom_up(body, study, ref.ground_wrench)
    assert np.allclose(base[:, :3], ref.torques_Nm[:, :3], atol=1e-10)
    for dw, expect in (((fx, 0, 0), [0, knee[1] * fx, hip[1] * fx]),
                       ((0, fz, 0), [0, -knee[0] * fz, -hip[0] * fz]),
                       ((0, 0, my), [-my, -my, -my])):
        d = U._bottom_up(body, study, ref.ground_wrench + np.array(dw))[:, :3] - base[:, :3]
        assert np.allclose(d[0], expect, atol=1e-10)


def test_force_plate_study_on_trial(study):
    fp = U.force_plate_study(study)
    for lv in ("0.2", "2"):
        assert fp["Fx"][lv]["M1"]["rmse"] < 1e-9 and fp["Fz"][lv]["M1"]["rmse"] < 1e-9
        for t in U.STANCE_TORQUES:
            assert fp["My"][lv][t]["rmse"] == pytest.approx(U.FORCE_PLATE_ERRORS["My"][lv], rel=1e-9)
    assert fp["Fx"]["2"]["M3"]["rmse"] == pytest.approx(10 * fp["lever_arm_Nm_per_N"]["hip_Fx"], rel=1e-9)
    assert 0.3 < fp["lever_arm_Nm_per_N"]["knee_Fx"] < fp["lever_arm_Nm_per_N"]["hip_Fx"] < 0.95


def test_build_models_reject_bad_side(study):
    with pytest.raises(ValueError, match="stance"):
        U.build_stance_model(study.body, "middle")
    with pytest.raises(ValueError, match="stance"):
        U.build_hip_model(study.body, "middle")


def test_thesis_tables_transcribed():
    t = U.thesis_tables()
    assert t["table_5_1"]["mass"]["M1"]["rmse_mean"] == [0.337, 0.679, 0.993]
    assert t["table_5_2"]["inertia"]["M5"]["nrmse_max"] == [1.453, 2.996, 4.612]
    assert t["table_5_3"]["W1"]["rmse"]["M1"] == 15.181
    assert t["table_5_4"]["My"]["2"]["M3"]["nrmse"] == 52.176


def test_length_inertial_only_keeps_the_joints_and_scales_com_and_inertia(study):
    """Same draws as the length family; lengths unchanged; COM ∝ L and inertia ∝ L² with the
    renormalised length ratio of the physical family."""
    eps = U.draw_errors("length_inertial_only", 10, 3, seed=2)
    np.testing.assert_array_equal(eps, U.draw_errors("length", 10, 3, seed=2))
    b0 = study.body
    for e in eps:
        phys = U.perturb_body(b0, "length", e)
        narrow = U.perturb_body(b0, "length_inertial_only", e)
        r = phys.lengths_m / b0.lengths_m
        np.testing.assert_array_equal(narrow.lengths_m, b0.lengths_m)
        np.testing.assert_allclose(narrow.com_along_m, b0.com_along_m * r, rtol=1e-14)
        np.testing.assert_allclose(narrow.inertia_kgm2, b0.inertia_kgm2 * r**2, rtol=1e-14)
        np.testing.assert_array_equal(narrow.mass_kg, b0.mass_kg)
    with pytest.raises(ValueError, match="unknown BSP family"):
        U.draw_errors("width", 10, 3)
