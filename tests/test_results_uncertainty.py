"""results/uncertainty.json is reproduced by the library (cheap subset: force plates, weights,
reference ranges; the BSP statistics are checked for completeness and internal consistency)."""

import pytest

from gaitlib.studies import uncertainty as U
from gaitlib.book.results import read_results
from gaitlib.core.formatting import rounded


@pytest.fixture(scope="module")
def res():
    return read_results("uncertainty")


@pytest.fixture(scope="module")
def study(trial):
    return U.prepare_study(trial)


def test_layout(res):
    assert res["n_samples"] == 1000
    assert "bsp_study_seconds" in res  # wall time: stored, never compared
    for fam in U.FAMILIES:
        for lv in ("5", "10", "15"):
            for t in U.TORQUES:
                s = res["bsp"][fam][lv][t]
                assert set(s) == {"rmse_mean", "rmse_sd", "rmse_max", "nrmse_mean", "nrmse_sd", "nrmse_max"}
                assert 0 <= s["rmse_mean"] <= s["rmse_max"]
    assert set(res["weights"]) == {"W1", "W2"}
    assert set(res["lever_arm_Nm_per_N"]) == {"knee_Fx", "hip_Fx"}


def test_force_plate_and_ranges_reproduced(res, study):
    fp = rounded(U.force_plate_study(study))
    for comp in ("Fx", "Fz", "My"):
        for lv in ("0.2", "2"):
            for t in U.STANCE_TORQUES:
                for k in ("rmse", "nrmse"):
                    assert res["force_plate"][comp][lv][t][k] == pytest.approx(fp[comp][lv][t][k], abs=1e-6)
    for k in ("knee_Fx", "hip_Fx"):
        assert res["lever_arm_Nm_per_N"][k] == pytest.approx(fp["lever_arm_Nm_per_N"][k], abs=1e-6)
    assert res["n_instants"] == study.n_instants
    for j, t in enumerate(U.TORQUES):
        assert res["torque_range_Nm"][t] == pytest.approx(study.torque_range_Nm[j], abs=1e-6)


def test_weights_reproduced(res, study):
    w = U.weights_study(study)
    for kind in ("W1", "W2"):
        for j, t in enumerate(U.TORQUES):
            assert res["weights"][kind][t]["rmse"] == pytest.approx(w[kind]["rmse"][j], abs=1e-6)
            assert res["weights"][kind][t]["nrmse"] == pytest.approx(w[kind]["nrmse"][j], abs=1e-6)


def test_bsp_subset_reproduced(res, study):
    """One regressor family at one level, all 1000 samples (about a second)."""
    s = rounded(U.bsp_study(study, "inertia", 10, n_samples=res["n_samples"], seed=0).summary())
    for t in U.TORQUES:
        for k, v in s[t].items():
            assert res["bsp"]["inertia"]["10"][t][k] == pytest.approx(v, abs=1e-6)


def test_length_variant_reproduced(res, study):
    """The thesis-comparable length reading (COM and inertia only), ±10 %, all 1000 samples."""
    s = rounded(U.bsp_study(study, "length_inertial_only", 10, n_samples=res["n_samples"], seed=0).summary())
    for t in U.TORQUES:
        for k, v in s[t].items():
            assert res["bsp"]["length_inertial_only"]["10"][t][k] == pytest.approx(v, abs=1e-6)
    assert set(res["bsp"]["length_inertial_only"]) == {"5", "10", "15"}


def test_refit_control_and_plate_check_reproduced(res, study, trial):
    """The noise-floor control of the weighting study and the reference-vs-plates check."""
    floor = U.refit_noise_floor(study, margin_s=res["weights_refit_noise"]["margin_s"])
    for j, t in enumerate(U.TORQUES):
        assert res["weights_refit_noise"][t]["rmse"] == pytest.approx(floor["rmse"][j], abs=1e-6)
    vp = U.reference_vs_plates(study, trial)
    assert res["reference_vs_plates"]["rmse_My_Nm"] == pytest.approx(vp["rmse"][2], abs=1e-6)
    assert res["reference_vs_plates"]["max_abs_My_Nm"] == pytest.approx(vp["max_abs_My_Nm"], abs=1e-6)
    assert res["bezier_margin_s"] == study.bezier_margin_s == 0.10
    # the fix this chapter states: no single support starts with a large dorsiflexor moment
    assert res["reference_vs_plates"]["min_start_M1_Nm"] > -60.0
    assert res["torque_range_Nm"]["M1"] < 210.0  # 291 N·m with the 50 ms margin
