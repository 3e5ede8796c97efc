"""The committed headline numbers of the modelling chapter (results/modelling.json) are
reproduced by the library."""

import numpy as np
import pinocchio as pin
import pytest

from gaitlib.body import anthropometry as an
from gaitlib.body import model as gm
from gaitlib.protocols.joint_centres import joint_centres
from gaitlib.book.results import read_results
from gaitlib.core.formatting import rounded


@pytest.fixture(scope="module")
def res() -> dict:
    return read_results("modelling")


def test_model_sizes_and_masses(res, trial):
    b3 = an.bsp_thesis_3d()
    m3 = gm.build_thesis_3d_model(b3)
    assert res["thesis_3d"] == rounded({"nv": 57, "n_bodies": 18, "total_mass_kg": pin.computeTotalMass(m3)})
    assert m3.nv == 57 and m3.njoints - 1 == 18
    mass, height = trial.subject.mass_kg, trial.subject.height_m
    g = an.trial_geometry(height)
    bt = an.bsp_trial(mass, height, geometry=g)
    mt = gm.build_trial_model(bt, geometry=g)
    assert res["trial_model"] == rounded({"nv": mt.nv, "n_bodies": mt.njoints - 1,
                                          "total_mass_kg": pin.computeTotalMass(mt)})
    assert res["trial_model"]["nv"] == 27
    m2 = gm.build_thesis_2d_model(an.bsp_2d_from_3d(b3))
    assert res["model_2d"]["nv"] == m2.nv == 16
    mt2 = gm.build_trial_2d_model(an.bsp_2d_from_3d(bt, rules=an.TRIAL_2D_RULES), geometry=g)
    assert res["trial_model_2d"] == {"nv": mt2.nv, "n_bodies": mt2.njoints - 1}


def test_bsp_vs_table_3_4(res):
    cmp = an.compare_bsp(an.bsp_thesis_3d(), an.thesis_table_3_4())
    for q in ("mass", "com", "inertia"):
        v, seg = cmp.max_rel(q)
        assert res["bsp_vs_table_3_4_max_rel_diff"][q] == pytest.approx(rounded(v), abs=1e-6)
        assert res["bsp_vs_table_3_4_max_rel_segment"][q] == seg
    assert res["table_3_4_mass_sum_kg"] == pytest.approx(73.999, abs=1e-6)


def test_formulation_agreement(res):
    """Natural coordinates vs RNEA on the chapter's synthetic motion (a shorter time grid)."""
    m2 = gm.build_thesis_2d_model(an.bsp_2d_from_3d(an.bsp_thesis_3d()))
    pose = gm.reference_configuration(m2, root_position_m=(0, 0, 0.95))
    pose[2:] = np.radians([-5, 10, 25, -20, -20, -35, 30, 5, -10, 0, -25, 50, 10, 0])
    motion = gm.SmoothMotion.random(pose, np.r_[0.1, 0.05, np.full(14, 0.4)], seed=7)
    agree = gm.formulation_agreement(m2, motion, np.linspace(0.0, 0.8, 17))
    assert agree.max_rel < 1e-9
    assert res["formulation_agreement_max_rel"] == pytest.approx(rounded(agree.max_rel), abs=1e-6)
    assert res["element_kinetic_energy_max_rel"] < 1e-9


def test_trial_segment_lengths(res, trial):
    centres = joint_centres("hbm2", {label: trial.marker(label) for label in trial.labels})
    lengths = centres.segment_lengths()
    assert set(res["trial_segment_length_mm"]) == {"RT", "LT", "RS", "LS", "RHF", "LHF"}
    for seg, stats in res["trial_segment_length_mm"].items():
        x = 1000 * lengths[seg]
        expect = rounded({"mean_mm": x.mean(), "sd_mm": x.std(ddof=1), "range_mm": x.max() - x.min()})
        for k, v in expect.items():
            assert stats[k] == pytest.approx(v, abs=1e-6), (seg, k)
