"""The committed contact-model numbers (results/contact.json) are reproduced by the library.

The CMA-ES runs themselves live in benchmarks/contact_identification.py
(results/benchmarks_contact.json); here the stored optima are re-evaluated on the data, which
is cheap, and the chapter's numbers are checked against them and against the benchmark.
"""

import numpy as np
import pytest

from gaitlib.contact import spheres as C
from gaitlib.book.results import read_results


@pytest.fixture(scope="module")
def committed():
    return read_results("contact")


@pytest.fixture(scope="module")
def bench():
    return read_results("benchmarks_contact")


@pytest.fixture(scope="module")
def tc(trial_ida):
    return C.prepare_trial(trial_ida)


def test_belt_speeds_and_sole_frames_reproduced(tc, committed):
    for s in C.SIDES:
        assert committed["belt_speed_m_s"][s] == pytest.approx(tc.belt_speed_m_s[s], rel=1e-8)
        assert committed["sphere_z_m"][s] == pytest.approx(tc.kin[s].sphere_z_m, rel=1e-8)
        assert committed["flat_foot_capacity_N"][s] == pytest.approx(C.flat_foot_capacity_N(tc, s), rel=1e-8)
    assert 1.0 < tc.belt_speed_m_s["right"] < 1.2 and 1.0 < tc.belt_speed_m_s["left"] < 1.2


def test_ida_approach_fit_reproduced(tc, committed, bench):
    fit = C.Identification.from_record(bench["normal_fit"]["fit"])
    np.testing.assert_allclose(fit.x, committed["ida_approach"]["x"], rtol=1e-9)
    prob = C.normal_problem(tc, [C.training_window(tc)])
    e = prob.errors(fit.x[None])[0]
    for i, c in enumerate(C.COMPONENTS):
        assert committed["ida_approach"]["nrmse"][c] == pytest.approx(e[i], rel=1e-8)
    assert prob.objective(fit.x[None])[0] == pytest.approx(bench["normal_fit"]["fit"]["objective"], rel=1e-6)
    assert committed["ida_approach"]["evaluations"] == bench["speed"]["identification_evaluations"]
    assert committed["ida_approach"]["seconds"] == pytest.approx(bench["speed"]["identification_seconds"], rel=1e-9)


def test_heldout_nrmse_reproduced(tc, committed, bench):
    fit = C.Identification.from_record(bench["normal_fit"]["fit"])
    w0 = C.training_window(tc)
    others = [w for w in tc.windows if w is not w0]
    mean = C.score_fit(tc, fit, others)["mean"]
    for c in C.COMPONENTS:
        assert committed["heldout_nrmse"][c] == pytest.approx(mean[c], rel=1e-8)


def test_sphere_count_scores_reproduced(tc, committed, bench):
    w0 = C.training_window(tc)
    for n in ("1", "4"):
        fit = C.Identification.from_record(bench["sphere_count"][n]["fit"])
        sc = C.plate_fz_scores(tc, fit, w0)
        assert committed["n_spheres_study"][n]["rmse_Fz_N"] == pytest.approx(sc["rmse_Fz_N"], rel=1e-8)
        assert committed["n_spheres_study"][n]["nrmse_Fz"] == pytest.approx(sc["nrmse_Fz"], rel=1e-8)


def test_sharing_table_reproduced(tc, committed, bench):
    fit = C.Identification.from_record(bench["sharing"]["fit"])
    methods = {"cm": C.cm_sharing(tc, fit), "cm_corrected": C.cm_sharing(tc, fit, corrected=True),
               "cfp": tc.res.sharing["cfp"], "sta": tc.res.sharing["sta"]}
    sc = C.sharing_scores(tc, methods)
    assert committed["n_double_supports_scored"] == sc["n_double_supports"] == 6
    for m in methods:
        for role in ("trailing", "leading"):
            for c in ("Fz", "Mx", "My"):
                assert committed["sharing_rmse"][m][role][c] == pytest.approx(sc[m][role][c], rel=1e-8)
    # the corrected contact model adds up to G̃ in every double support
    tot = tc.res.ground_total().vector
    both = methods["cm_corrected"].feet["left"].vector + methods["cm_corrected"].feet["right"].vector
    ok = np.isfinite(both).all(axis=1)
    np.testing.assert_allclose(both[ok], tot[ok], atol=1e-8)


def test_synthetic_numbers_come_from_the_benchmark(committed, bench):
    syn = bench["synthetic"]
    assert committed["synthetic_recovery_max_rel_err"] == syn["max_rel_err_all"]
    prob, x_true = C.synthetic_problem()
    assert prob.objective(x_true[None])[0] < 1e-12       # the truth is an exact fit
    best = next(r for r in syn["runs"] if r["seed"] == syn["best_seed"])
    # (x is stored to 10 significant digits, so the objective agrees to about 1e-8)
    assert prob.objective(np.asarray(best["x"])[None])[0] == pytest.approx(best["objective"], rel=1e-6)


def test_fda_numbers_come_from_the_benchmark(committed, bench):
    fda, c = bench["fda"], committed["fda_approach"]
    # the whole identification as a user runs it (setup + compilation + CMA-ES), Issue #11
    assert c["evaluations"] == fda["evaluations"] == fda["fit"]["evaluations"]
    assert c["seconds"] == fda["seconds"] and fda["seconds"] >= fda["fit"]["seconds"]
    assert c["kinematics_rmse"]["position_mm"] == pytest.approx(max(fda["kinematics_rmse"]["position_mm"]), rel=1e-8)
    assert c["kinematics_rmse"]["angle_deg"] == pytest.approx(max(fda["kinematics_rmse"]["angle_deg"]), rel=1e-8)
    for k in ("Fz", "Mx", "My"):
        assert c["wrench_nrmse"][k] == pytest.approx(fda["wrench_nrmse"][k], rel=1e-6)
        ho = [h["nrmse"][k] for h in fda["heldout"] if "nrmse" in h]
        assert committed["fda_heldout_wrench_nrmse"][k] == pytest.approx(np.mean(ho), rel=1e-8)
    assert c["wrench_rmse"]["Fz_N"] == pytest.approx(fda["wrench_rmse"]["Fz_N"], rel=1e-6)
    # the stored objective is hᵀ NRMSE of Eq. (6.15) at the stored optimum
    e = fda["fit"]["nrmse"]
    assert fda["fit"]["objective"] == pytest.approx(e[2] + e[3] + e[4], rel=1e-8)


def test_fda_optimum_resimulates_to_its_stored_scores(tc, bench):
    """One EKF-controlled stance simulation (a few seconds): the stored FDA optimum gives the
    stored wrench NRMSE and tracking errors again."""
    from gaitlib.contact import foot_contact as FC

    fda = bench["fda"]
    st = FC.stance(tc, fda["side"])
    fit = C.Identification.from_record(fda["fit"])
    sc = FC.run_scores(st, FC.FDAProblem(st, fit.layout, Q_diag=tuple(fda["Q_diag"])).simulate(fit.x))
    for k in ("Fz", "Mx", "My"):
        assert sc["nrmse"][k] == pytest.approx(fda["wrench_nrmse"][k], rel=1e-5)
    np.testing.assert_allclose(sc["position_mm"], fda["kinematics_rmse"]["position_mm"], rtol=1e-5)
