"""The committed headline numbers (results/*.json) are reproduced by the library."""

import pytest

from gaitlib.motion import events
from gaitlib.book.results import read_results
from gaitlib.core.formatting import rounded


def test_data_chapter_numbers_reproduced(trial):
    res = read_results("data")
    assert res["n_frames"] == trial.n_frames == 1206
    assert res["n_markers"] == len(trial.labels) == 26
    assert res["marker_rate_hz"] == 100.0 and res["analog_rate_hz"] == 1000.0
    assert res["subject_mass_kg"] == pytest.approx(trial.subject.mass_kg, abs=1e-6)
    assert res["subject_height_m"] == pytest.approx(trial.subject.height_m, abs=1e-6)
    assert res["n_strides"] == {s: len(events.strides(trial.events, s)) for s in ("left", "right")}
    assert res["belt_speed_m_s"] == pytest.approx(events.belt_speed_m_s(trial, trial.events), abs=1e-6)
    for key, detector in (("plate", events.detect_events_plates),
                          ("foot_velocity", events.detect_events_foot_velocity),
                          ("hybrid", events.detect_events_hybrid)):
        summ = rounded(events.timing_error_summary(events.compare_events(detector(trial), trial.events)))
        for stat in ("mean", "max", "bias", "n_missed"):
            assert res["event_timing_error_ms"][key][stat] == pytest.approx(summ[stat], abs=1e-6)


def test_filter_benchmark_numbers_reproduced(tmp_path, trial):
    """results/benchmarks_filters.json (benchmarks/filter_choice.py): the first seed's hbm2
    trial, SSA and ``auto``, each stored method's all-joint RMSE over the frames but the 5 at
    each end, recomputed here from the truth; the stored best filter is the lowest median."""
    import numpy as np

    from gaitlib.io.trial import load_trial
    from gaitlib.kinetics.pipeline import run_ida
    from gaitlib.protocols.protocol import load_protocol
    from gaitlib.studies.synthetic import make_realistic_trial

    res = read_results("benchmarks_filters")
    cfg, pr = res["config"], res["protocols"]["hbm2"]
    r = load_protocol("hbm2").resolve(trial.labels)
    tmpl = {lab: trial.marker(lab)[100] for lab in r.label_of.values()}
    syn = make_realistic_trial(tmp_path / "s.c3d", "hbm2", tmpl, mass_kg=pr["mass_kg"], height_m=1.72, seed=0,
                               origin_depth_m=cfg["origin_depth_m"])
    synthetic = load_trial(syn.path)
    k = cfg["trim_frames"]
    for filt in ("ssa", "auto"):
        ida = run_ida(synthetic, filter=filt, methods=tuple(cfg["methods"]))
        for m in cfg["methods"]:
            err = ida.torques[m][k:-k, 6:] - syn.torques_Nm[k:-k, 6:]
            rmse = float(np.sqrt(np.nanmean(err**2)))
            assert pr["errors"][filt][m]["per_seed_all_joints_rmse_Nm"][0] == pytest.approx(rmse, rel=1e-6)
    for m in cfg["methods"]:
        med = {f: pr["errors"][f][m]["all_frames"]["all"]["rmse_Nm"]["median"] for f in cfg["filters"]}
        assert pr["best_filter"][f"{m}/all_frames/all"] == min(med, key=med.get)
