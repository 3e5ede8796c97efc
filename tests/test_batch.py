"""gaitlib.apps.batch: many trials through a local process pool and a Dask cluster; bad files
are reported, none is lost, and the outputs equal single runs of ``gaitlib ida``."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from gaitlib.apps import batch, cli


@pytest.fixture(scope="module")
def single_run(tmp_path_factory, trial_file):
    """The reference: ``gaitlib ida`` on the real trial, run once in this process."""
    out = tmp_path_factory.mktemp("single")
    assert cli.main(["ida", str(trial_file), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def trials(tmp_path_factory, trial_file):
    """Copies of the real trial (two good, in two folders with the same stem) and two bad
    ones: a truncated copy and a path that does not exist."""
    d = tmp_path_factory.mktemp("trials")
    (d / "a").mkdir()
    (d / "b").mkdir()
    good = [d / "a" / "walk.c3d", d / "b" / "walk.c3d"]
    for g in good:
        shutil.copy(trial_file, g)
    raw = trial_file.read_bytes()
    (d / "truncated.c3d").write_bytes(raw[: len(raw) // 2])
    return {"good": good, "truncated": d / "truncated.c3d", "missing": d / "missing.c3d"}


def _same_outputs(run_dir: Path, reference: Path) -> None:
    for name in ("joint_moments.csv", "joint_moments.sto", "foot_wrenches.csv"):
        assert (run_dir / name).read_bytes() == (reference / name).read_bytes(), name
    a, b = (json.loads((p / "summary.json").read_text()) for p in (run_dir, reference))
    a.pop("trial"), b.pop("trial")
    assert a == b


def _check_outcomes(outcomes, trials, single_run, n_good):
    """The first ``n_good`` outcomes ok with the single run's files; the bad ones reported."""
    by_trial = {o.trial: o for o in outcomes}
    assert [o.trial for o in outcomes] == [str(p) for p in (trials["good"][1], trials["truncated"], trials["missing"])]
    for o in outcomes[:n_good]:
        assert o.status == "ok" and o.exit_code == 0 and o.error == ""
        _same_outputs(Path(o.out_dir), single_run)
        ref = json.loads((single_run / "summary.json").read_text())
        assert o.headline["consistency_residual_mm"] == ref["consistency_residual_rms_mm"]
        assert o.headline["dynamic_residual_pct_bw"] == ref["dynamic_residual"]["force_rms_pct_bw"]  # plate-driven
        assert o.headline["trailing_Fz_rmse_N"] is None  # only the thesis's methods share double supports
    bad = by_trial[str(trials["truncated"])]
    assert bad.status == "failed" and bad.exit_code == 2 and "truncated" in bad.error.lower()
    gone = by_trial[str(trials["missing"])]
    assert gone.status == "failed" and gone.exit_code == 2 and "missing.c3d" in gone.error


def test_dask_cluster_batch_through_the_cli(dask_client, trials, single_run, tmp_path, capsys):
    """``gaitlib batch … --scheduler ADDRESS`` on a 2-worker LocalCluster: the good copy
    gives the single run's files, the two bad ones are reported with their error line, and
    the CSV lists all three, in the order given."""
    paths = [trials["good"][0], trials["truncated"], trials["missing"]]
    code = cli.main(["batch", *map(str, paths), "--out", str(tmp_path), "--scheduler", dask_client.scheduler.address])
    assert code == 1  # some trials failed, the batch still finished
    printed = capsys.readouterr().out
    assert "1 of 3 trials ok" in printed and "truncated" in printed
    with (tmp_path / "batch_summary.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == ["ok", "failed", "failed"]
    assert [Path(r["trial"]).name for r in rows] == ["walk.c3d", "truncated.c3d", "missing.c3d"]
    _same_outputs(Path(rows[0]["out_dir"]), single_run)
    assert rows[1]["error"] and rows[2]["error"]
    assert float(rows[0]["consistency_residual_mm"]) == pytest.approx(
        json.loads((single_run / "summary.json").read_text())["consistency_residual_rms_mm"], rel=1e-5)


def test_local_process_pool_batch(trials, single_run, tmp_path):
    """The default executor (local processes): one good copy and the two bad files."""
    paths = [trials["good"][1], trials["truncated"], trials["missing"]]
    outcomes = batch.run_batch(paths, tmp_path, workers=2, progress=False)
    _check_outcomes(outcomes, trials, single_run, n_good=1)


def test_dask_executor_object_and_bad_options(dask_client, trials, single_run, tmp_path):
    """Any concurrent.futures executor serves: the Dask client's own executor, with an IDA
    option passed to every trial (an unknown sharing method fails each trial, not the batch)."""
    outcomes = batch.run_batch([trials["missing"], trials["truncated"]], tmp_path,
                               executor=dask_client.get_executor(pure=False), ida_args=["--sharing", "nope"])
    assert [o.status for o in outcomes] == ["failed", "failed"]
    assert all(o.exit_code == 2 and "invalid choice" in o.error for o in outcomes)
    with pytest.raises(ValueError, match="workers must be ≥ 1"):
        batch.run_batch([], tmp_path, workers=0)


def test_output_folders_of_repeated_stems(tmp_path):
    dirs = batch._out_dirs([Path("a/walk.c3d"), Path("b/walk.c3d"), Path("run.c3d"), Path("c/walk.c3d")], tmp_path)
    assert [d.name for d in dirs] == ["walk", "walk_2", "run", "walk_3"]


def test_unreachable_scheduler_is_a_clear_error(tmp_path, trials, capsys):
    code = cli.main(["batch", str(trials["missing"]), "--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9",
                     "--connect-timeout", "0.5"])
    assert code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
