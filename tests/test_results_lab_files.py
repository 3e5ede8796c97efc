"""The two BTK overground Plug-in-Gait walks with default options: moments and angles against
the Plug-in-Gait outputs stored in the files (an independent model of the same measurement),
the CLI on each, and results/lab_files.json reproduced (chapter 03b_lab_files)."""

import json

import pytest

from gaitlib.apps.cli import main
from gaitlib.book.results import read_results
from gaitlib.core.formatting import rounded
from gaitlib.io.data import btk_path
from gaitlib.studies.lab_files import run_lab_file

WALKS = ("PiG_Motion3_FF", "PiG_Motion-FlatFoot-Full")


@pytest.fixture(scope="module")
def runs():
    return {stem: run_lab_file(btk_path(stem), name=stem) for stem in WALKS}


@pytest.mark.parametrize("stem", WALKS)
def test_plate_driven_moments_agree_with_plug_in_gait(runs, stem):
    """In plate-driven single support, against PiG's stored moments passed through our filter
    (like for like): r ≥ 0.95 and RMSE ≤ 0.10 N·m/kg at hip, knee, ankle; as stored, RMSE ≤
    0.10 N·m/kg still; CFP on the same frames is far off (it puts G̃ on the stance foot)."""
    run = runs[stem]
    for joint, v in run.agreement["filtered"]["plates"].items():
        assert v["n_frames"] > 50, (joint, v)
        assert v["r"] >= 0.95 and v["rmse_Nm_per_kg"] <= 0.10, (stem, joint, v)
    for joint, v in run.agreement["as_stored"]["plates"].items():
        assert v["rmse_Nm_per_kg"] <= 0.10, (stem, joint, v)
    assert max(v["rmse_Nm_per_kg"] for v in run.agreement["filtered"]["cfp"].values()) > 0.2


@pytest.mark.parametrize("stem", WALKS)
def test_angles_agree_with_plug_in_gait(runs, stem):
    limits = {"hip": 2.0, "knee": 2.0, "ankle": 3.0}
    angles = runs[stem].angles
    assert set(angles) == set(limits)
    for joint, lim in limits.items():
        assert angles[joint]["rmse_deg"] <= lim, (stem, joint, angles[joint])


@pytest.mark.parametrize("stem", WALKS)
def test_the_plates_weigh_the_subject_near_the_files_mass(runs, stem):
    run = runs[stem]
    assert run.weighed_kg == pytest.approx(run.trial.subject.mass_kg, rel=0.15), run.weighed_on


@pytest.mark.parametrize("stem", WALKS)
def test_cli_defaults_run_plate_driven(tmp_path, stem):
    out = tmp_path / "out"
    assert main(["ida", str(btk_path(stem)), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sharing"] == "plates" and summary["dynamic_residual"]["n_frames"] > 0
    header = (out / "foot_wrenches.csv").read_text().splitlines()[0].split(",")
    assert header[-2:] == ["left_source", "right_source"]


def test_results_reproduced(runs):
    committed = read_results("lab_files")["walks"]
    for stem, run in runs.items():
        c = committed[stem]
        assert c["protocol"] == run.res.protocol.protocol.name
        assert c["sources"] == run.res.sharing["plates"].source_counts()
        for variant, by_method in run.agreement.items():
            for method, by_joint in by_method.items():
                for joint, v in by_joint.items():
                    for k in ("r", "rmse_Nm_per_kg"):
                        assert rounded(v[k]) == pytest.approx(c["agreement"][variant][method][joint][k], rel=1e-8)
        assert rounded(run.residual.force_rms_pct_bw) == pytest.approx(c["dynamic_residual"]["force_rms_pct_bw"],
                                                                      rel=1e-8)
