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
