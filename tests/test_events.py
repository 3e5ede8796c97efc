"""gaitlib.motion.events: plate-threshold and foot-velocity detectors, strides and phases."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitlib.motion import events as ev
from gaitlib.io.forceplates import ForcePlate
from gaitlib.io.trial import GaitEvent, SubjectInfo, Trial


def _synthetic_trial(fz: np.ndarray, *, foot_z=None, rate=100.0, ratio=10, cop_y=0.1) -> Trial:
    """One plate under the left foot, the right foot far away; ``fz`` at the analog rate."""
    n = len(fz) // ratio
    labels = ("LHEE", "LMT2", "RHEE", "RMT2")
    markers = np.zeros((n, 4, 3))
    markers[:, 0] = [0.0, 0.1, 0.05]
    markers[:, 1] = [0.2, 0.1, 0.05]
    markers[:, 2] = [0.0, -0.5, 0.05]
    markers[:, 3] = [0.2, -0.5, 0.05]
    if foot_z is not None:
        markers[:, 0, 2] = markers[:, 1, 2] = foot_z
    force = np.column_stack([np.zeros_like(fz), np.zeros_like(fz), fz])
    # COP at (0.1, cop_y): with origin at 0 and h = 0, M = (cop_y Fz, −cop_x Fz, 0)
    moment = np.column_stack([cop_y * fz, -0.1 * fz, np.zeros_like(fz)])
    plate = ForcePlate(index=0, corners_m=np.array([[0.5, 0.3, 0], [0.5, -0.3, 0], [-0.5, -0.3, 0], [-0.5, 0.3, 0]]),
                       origin_m=np.zeros(3), rotation=np.eye(3), force_N=force, moment_Nm=moment,
                       rate_hz=rate * ratio)
    return Trial(path=Path("synthetic"), labels=labels, markers_m=markers, marker_rate_hz=rate, first_frame=0,
                 plates=(plate,), analog_rate_hz=rate * ratio, subject=SubjectInfo(), events=(),
                 lab_from_c3d=np.eye(3))


def test_plate_threshold_events_are_interpolated_crossings():
    """Fz ramps 0 → 500 N over 100 samples from sample 1000, holds, ramps down from 6000:
    20 N is crossed at sample 1004 (t = 1.004 s) and at 6096 (t = 6.096 s)."""
    fz = np.zeros(10_000)
    fz[1000:1100] = np.linspace(0, 500, 100, endpoint=False)
    fz[1100:6000] = 500.0
    fz[6000:6100] = np.linspace(500, 0, 100, endpoint=False)
    trial = _synthetic_trial(fz)
    events = ev.detect_events_plates(trial)
    assert [(e.side, e.kind) for e in events] == [("left", "foot_strike"), ("left", "foot_off")]
    assert events[0].time_s == pytest.approx(1.004, abs=1e-9)
    assert events[1].time_s == pytest.approx(6.0 + 96 / 1000 + 0.0 / 1000, abs=1e-3)
    assert ev.plate_feet(trial) == {0: "left"}


def test_plate_noise_spikes_are_ignored():
    fz = np.zeros(10_000)
    fz[2000:7000] = 400.0
    fz[500:520] = 60.0  # 20 ms spike: not a contact
    fz[4000:4030] = 0.0  # 30 ms drop inside stance: not a foot off
    events = ev.detect_events_plates(_synthetic_trial(fz))
    assert [e.kind for e in events] == ["foot_strike", "foot_off"]


def test_foot_velocity_finds_the_extrema_of_vertical_velocity():
    """Foot-centre height made of smooth bumps; its velocity's peak (foot off) and landing
    trough (foot strike) are known from the construction."""
    rate = 100.0
    t = np.arange(0, 6, 1 / rate)
    z = np.full_like(t, 0.05)
    lifts = [0.6, 1.8, 3.0, 4.2]
    for t0 in lifts:  # raised-cosine swing of 0.45 s and 0.10 m: vz peaks at t0 + 0.1125
        s = (t - t0) / 0.45
        inside = (s >= 0) & (s <= 1)
        z[inside] += 0.05 * (1 - np.cos(2 * np.pi * s[inside]))
    fz = np.zeros(len(t) * 10)
    trial = _synthetic_trial(fz, foot_z=z, rate=rate)
    events = ev.detect_events_foot_velocity(trial, cutoff_hz=15.0)
    fo = [e.time_s for e in events if e.side == "left" and e.kind == "foot_off"]
    fs = [e.time_s for e in events if e.side == "left" and e.kind == "foot_strike"]
    np.testing.assert_allclose(fo, np.array(lifts) + 0.1125, atol=0.006)
    np.testing.assert_allclose(fs, np.array(lifts[:-1]) + 0.3375, atol=0.006)


def test_strides_and_phases_by_hand():
    """Left: FS 0.0, FO 0.6, FS 1.0; right: FO 0.1, FS 0.5, FO 1.1.
    Double support inside the left stride: [0, 0.1] and [0.5, 0.6] → 0.2 s = 20 %."""
    E = GaitEvent
    events = [E(0.0, 0, "left", "foot_strike"), E(0.1, 10, "right", "foot_off"),
              E(0.5, 50, "right", "foot_strike"), E(0.6, 60, "left", "foot_off"),
              E(1.0, 100, "left", "foot_strike"), E(1.1, 110, "right", "foot_off"),
              E(-0.5, 0, "right", "foot_strike")]
    (st,) = ev.strides(events, "left")
    assert st.stance_pct == pytest.approx(60.0) and st.swing_pct == pytest.approx(40.0)
    assert st.double_support_pct == pytest.approx(20.0)


def test_compare_events_pairs_nearest_of_same_kind():
    E = GaitEvent
    ref = [E(1.0, 0, "left", "foot_strike"), E(2.0, 0, "left", "foot_off")]
    det = [E(1.012, 0, "left", "foot_strike"), E(1.99, 0, "right", "foot_off")]
    rows = ev.compare_events(det, ref)
    assert rows[0]["error_ms"] == pytest.approx(12.0)
    assert np.isnan(rows[1]["error_ms"])  # no left foot off detected
    summ = ev.timing_error_summary(rows)
    assert summ["n_matched"] == 1 and summ["n_missed"] == 1 and summ["max"] == pytest.approx(12.0)


# ----------------------------------------------------------------- the real trial

def test_real_trial_detectors_agree_with_stored_events(trial):
    fva = ev.compare_events(ev.detect_events_foot_velocity(trial), trial.events)
    plates = ev.compare_events(ev.detect_events_plates(trial), trial.events)
    fva_err = np.array([r["error_ms"] for r in fva])
    assert np.isfinite(fva_err).sum() >= 40
    assert np.nanmax(np.abs(fva_err)) < 40.0
    fs = np.array([r["error_ms"] for r in plates if r["kind"] == "foot_strike"])
    assert np.nanmax(np.abs(fs)) < 40.0 and np.isfinite(fs).sum() >= 18


def test_real_trial_strides_and_belt_speed(trial):
    for side in ("left", "right"):
        strides = ev.strides(trial.events, side)
        assert len(strides) == 10
        assert all(55 < s.stance_pct < 70 for s in strides)
    belt = ev.belt_speed_m_s(trial, trial.events)
    # independent: the MT2 marker alone rides the belt at the same speed in mid-stance
    belt_mt2 = ev.belt_speed_m_s(trial, trial.events, feet={"left": ("LMT2", "LMT2"), "right": ("RMT2", "RMT2")})
    assert 0.8 < belt < 1.5
    assert belt_mt2 == pytest.approx(belt, rel=0.05)


def test_plate_feet_on_real_trial(trial):
    assert ev.plate_feet(trial) == {0: "left", 1: "right"}


def test_no_plates_is_a_clear_error(trial):
    from dataclasses import replace

    with pytest.raises(ValueError, match="no force plates"):
        ev.detect_events_plates(replace(trial, plates=()))


# ------------------------------------------- hybrid detector on a treadmill trial of known events

def _treadmill_trial(*, shared_stride: int = 2, n_strides: int = 5, stride_s: float = 1.1, stance_s: float = 0.66,
                     end_after_strike_s: float = 0.08, rate: float = 100.0, ratio: int = 10):
    """Two belts (left plate y > 0, right plate y < 0), feet and sacrum markers of known events.

    Left foot strikes at 0.3 + k·stride_s, the right foot half a stride later; each stance
    lasts ``stance_s``. The toe's distance ahead of the sacrum is a cosine of the stride
    period with its minimum at foot off (Zeni's criterion exactly); the sacrum bobs at the
    step frequency. In swing the foot centre rises 0.10 m and falls, then a second, 0.03 m
    bump lands it 0.08 s after foot strike (the forefoot settling), so the foot-velocity
    landing trough lies at a constant offset from foot strike. Each foot loads its plate with
    600 N, reached by a 30 ms half-cosine ramp after foot strike and left by one before foot
    off (20 N is crossed 3.5 ms after strike and before off). The right stance
    ``shared_stride`` lands across the belt gap: half its load on the left plate, which then
    carries both feet from the previous left strike to the next left foot off. The recording
    ends ``end_after_strike_s`` after the last left strike, during its landing.

    Returns the trial and its events as (time_s, side, kind), sorted.
    """
    half = 0.5 * stride_s
    truth = []
    t_end = 0.3 + n_strides * stride_s + end_after_strike_s
    for k in range(-1, n_strides + 1):
        for side, t0 in (("left", 0.3 + k * stride_s), ("right", 0.3 + half + k * stride_s)):
            truth += [(t0, side, "foot_strike"), (t0 + stance_s, side, "foot_off")]
    truth = sorted(e for e in truth if 0.0 < e[0] < t_end)
    n = int(round(t_end * rate))
    t = np.arange(n) / rate
    t_an = np.arange(n * ratio) / (rate * ratio)
    x_sacrum = 0.02 * np.sin(2 * np.pi * t / half)
    labels = ("LHEE", "LMT2", "RHEE", "RMT2", "LPSIS", "RPSIS")
    markers = np.zeros((n, len(labels), 3))
    markers[:, 4] = np.column_stack([x_sacrum - 0.1, np.full(n, 0.05), np.full(n, 1.0)])
    markers[:, 5] = np.column_stack([x_sacrum - 0.1, np.full(n, -0.05), np.full(n, 1.0)])
    fz = {p: np.zeros(len(t_an)) for p in ("left", "right")}
    mx = {p: np.zeros(len(t_an)) for p in ("left", "right")}
    my = {p: np.zeros(len(t_an)) for p in ("left", "right")}
    swing = stride_s - stance_s + 0.08
    for j, side in enumerate(("left", "right")):
        offs = [e[0] for e in truth if e[1] == side and e[2] == "foot_off"]
        t_fo = offs[0] if offs else 0.3
        x_toe = x_sacrum + 0.25 - 0.35 * np.cos(2 * np.pi * (t - t_fo) / stride_s)
        z = np.full(n, 0.05)
        for fo in np.arange(t_fo - 2 * stride_s, t_end, stride_s):
            s = (t - fo) / swing
            for a, b, h in ((0.0, 0.55, 0.10), (0.45, 1.0, 0.03)):
                u = (s - a) / (b - a)
                inside = (u >= 0) & (u <= 1)
                z[inside] += 0.5 * h * (1 - np.cos(2 * np.pi * u[inside]))
        y = 0.15 if side == "left" else -0.15
        markers[:, 2 * j] = np.column_stack([x_toe - 0.2, np.full(n, y), z])
        markers[:, 2 * j + 1] = np.column_stack([x_toe, np.full(n, y), z])
        strikes = [e[0] for e in truth if e[1] == side and e[2] == "foot_strike"]
        for k, fs in enumerate(np.arange(0.3 + (half if side == "right" else 0.0) - stride_s, t_end, stride_s)):
            tau = t_an - fs
            ramp = np.clip(np.minimum(tau, stance_s - tau) / 0.03, 0.0, 1.0)
            load = 600.0 * 0.5 * (1 - np.cos(np.pi * ramp))
            x_foot = np.interp(t_an, t, x_toe - 0.1)
            shared = side == "right" and any(abs(fs - s_) < 1e-9 for s_ in strikes[shared_stride:shared_stride + 1])
            parts = (("left", 0.5, 0.03), ("right", 0.5, -0.03)) if shared else ((side, 1.0, y),)
            for plate, frac, y_cop in parts:
                fz[plate] += frac * load
                mx[plate] += y_cop * frac * load
                my[plate] += -x_foot * frac * load
            if shared:
                inside = (t >= fs) & (t <= fs + stance_s)
                markers[inside, 2:4, 1] = 0.0
    plates = []
    for k, plate in enumerate(("left", "right")):
        y0 = 0.25 if plate == "left" else -0.25
        corners = np.array([[1.0, y0 + 0.25, 0], [1.0, y0 - 0.25, 0], [-1.0, y0 - 0.25, 0], [-1.0, y0 + 0.25, 0]])
        force = np.column_stack([np.zeros_like(fz[plate]), np.zeros_like(fz[plate]), fz[plate]])
        moment = np.column_stack([mx[plate], my[plate], np.zeros_like(fz[plate])])
        plates.append(ForcePlate(index=k, corners_m=corners, origin_m=np.zeros(3), rotation=np.eye(3),
                                 force_N=force, moment_Nm=moment, rate_hz=rate * ratio))
    trial = Trial(path=Path("synthetic-treadmill"), labels=labels, markers_m=markers, marker_rate_hz=rate,
                  first_frame=0, plates=tuple(plates), analog_rate_hz=rate * ratio, subject=SubjectInfo(),
                  events=(), lab_from_c3d=np.eye(3))
    return trial, truth


@pytest.mark.parametrize("shared_stride", [2, 4])
def test_hybrid_detector_hits_known_events_with_a_shared_plate_and_an_end_strike(shared_stride):
    """Every known event is found once, nothing else: foot strikes within 8 ms (the plates'
    20 N is crossed 3.5–5 ms after contact; strikes on the shared plate come from the
    foot-velocity algorithm, bias-corrected on the clean contacts), foot offs within 1 ms
    (the toe-off criterion; the toe path is an exact cosine). The shared contact hides the
    left foot off before and the left strike after the crossing landing. The last strike is
    80 ms before the end (as on the real trial); with ``shared_stride=4`` it is on the shared
    plate (as there), so only the foot-velocity landing trough, cut by the end of the
    recording, can find it (without :func:`gaitlib.motion.events._censored_trough` it is missed)."""
    trial, truth = _treadmill_trial(shared_stride=shared_stride)
    contacts = ev.contact_table(trial)
    assert sum(c["shared"] for c in contacts) == 1
    shared = next(c for c in contacts if c["shared"])
    hidden = [e for e in truth if shared["start_s"] < e[0] <= shared["start_s"] + shared["duration_s"]
              and e[1] == "left"]
    assert [e[2] for e in hidden] == ["foot_off", "foot_strike"]
    assert (hidden[-1] == truth[-1]) == (shared_stride == 4)
    plate_rows = ev.compare_events(ev.detect_events_plates(trial), [GaitEvent(t, 0, s, k) for t, s, k in truth])
    assert sum(not np.isfinite(r["error_ms"]) for r in plate_rows) >= 2  # the plates alone miss them

    detected = ev.detect_events_hybrid(trial)
    assert [(e.side, e.kind) for e in detected] == [(s, k) for _, s, k in truth]
    err_ms = np.array([1000 * (d.time_s - t) for d, (t, _, _) in zip(detected, truth)])
    kinds = np.array([k for _, _, k in truth])
    assert np.abs(err_ms[kinds == "foot_strike"]).max() < 8.0
    assert np.abs(err_ms[kinds == "foot_off"]).max() < 1.0
    assert truth[-1][0] > trial.time_s[-1] - 0.1 and abs(err_ms[-1]) < 8.0


def test_toe_off_criterion_needs_the_sacrum():
    from gaitlib.core.errors import EventError

    trial, truth = _treadmill_trial()
    assert ev.sacrum_markers(trial) == ("LPSIS", "RPSIS")
    no_pelvis = replace(trial, labels=trial.labels[:4] + ("X1", "X2"))
    assert ev.sacrum_markers(no_pelvis) is None
    with pytest.raises(EventError, match="no sacrum markers"):
        ev.detect_foot_off_toe(no_pelvis)
    # without a sacrum the hybrid detector keeps the plates' foot offs (foot_off="unload")
    assert ev.detect_events_hybrid(no_pelvis) == ev.detect_events_hybrid(trial, foot_off="unload")


def test_toe_gaps_fall_back_to_the_plate_foot_offs():
    """A right toe with an unfilled gap (NaN): that side's foot offs are the plate-unload ones,
    the left side's still come from the toe-off criterion."""
    trial, truth = _treadmill_trial()
    markers = trial.markers_m.copy()
    markers[200:210, trial.labels.index("RMT2")] = np.nan
    gappy = replace(trial, markers_m=markers)
    toe = ev.detect_foot_off_toe(gappy)
    assert toe and {e.side for e in toe} == {"left"}
    hybrid = [e for e in ev.detect_events_hybrid(gappy) if e.kind == "foot_off"]
    unload = [e for e in ev.detect_events_hybrid(gappy, foot_off="unload") if e.kind == "foot_off"]
    assert [e for e in hybrid if e.side == "right"] == [e for e in unload if e.side == "right"]
    assert [e for e in hybrid if e.side == "left"] == [e for e in toe if e.side == "left"]


def _event_warnings(trial):
    import warnings

    from gaitlib.motion.events import warn_event_timing

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warn_event_timing(trial)
    return [str(w.message) for w in caught if "events and plates disagree" in str(w.message)]


def test_stored_events_checked_against_the_plates(trial):
    """The treadmill's stored events are within 30 ms of the plates' own (median 3–8 ms for
    strikes, 16–21 ms for offs): no warning. All events 100 ms late, or Left and Right swapped,
    are named with the measured figure."""
    from dataclasses import replace

    assert _event_warnings(trial) == []
    late = replace(trial, events=tuple(replace(e, time_s=e.time_s + 0.1) for e in trial.events))
    msgs = _event_warnings(late)
    assert any("foot strikes are 10" in m and "ms after the plates' own" in m for m in msgs), msgs
    other = {"left": "right", "right": "left"}
    swapped = replace(trial, events=tuple(replace(e, side=other[e.side]) for e in trial.events))
    assert any("contexts swapped" in m for m in _event_warnings(swapped)), _event_warnings(swapped)
