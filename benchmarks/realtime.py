"""Streaming IDA on the real trial: per-frame compute (p50, p99) and its split over the
stages, the algorithmic lag, and joint-torque accuracy against the offline chain.

Issue #15 targets: compute ≤ 1 ms per frame on 2 cores (10× headroom at 100 Hz), lag
≤ 50 ms, RMSE ≤ 5 % of each joint component's range.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/realtime.py``

The stream is calibrated on the first 2 s (subject model, plate of each foot, double-support
duration) and then fed all frames as fast as it can; the whole replay is timed five times
and each percentile is the minimum of the five (wall time per push; on a shared machine it
is inflated by the others' load, recorded as ``load_average``; ``compute_ms_p99_each_replay``
keeps every replay's p99, the ones the scheduler interrupted included). Accuracy is reported
against two offline references on the same frames:

``cpu_ms_p50``/``cpu_ms_p99`` are the same percentiles of the thread's CPU time per push: the
wall time less the time the scheduler gave the core to other processes.

* ``torque_rmse_pct_of_range``: the offline chain as the chapters run it (SSA on the
  markers, SSA on z, smoothing splines: a zero-phase smoother no causal filter can match at
  50 ms);
* ``torque_rmse_pct_of_range_same_filter``: the offline chain with the stream's own local
  fit in place of SSA + splines (:func:`gaitlib.realtime.offline_local_fit_torques`): what
  streaming itself costs (one Gauss–Newton step, causal phases, predicted toe offs).

``lag_scan`` repeats both at 30, 80 and 100 ms, and ``acc_fit_past8_order2`` at 50 ms with z̈
from a longer one-sided quadratic fit (:func:`gaitlib.realtime.local_fit_weights`). Records
``results/benchmarks_realtime.json``.
"""

from __future__ import annotations

import os

import numpy as np

from gaitlib.data import trial_path
from gaitlib.io import load_trial
from gaitlib.pipeline import run_ida
from gaitlib.realtime import STAGES, StreamingIDA, accuracy_against_offline, offline_local_fit_torques
from gaitlib.results import write_results

LAG_FRAMES = 5
REPEATS = 5


def _accuracy(out, offline, stream) -> tuple[dict, dict]:
    ssa = accuracy_against_offline(out, offline.torques["cfp"], offline.model)
    ref = offline_local_fit_torques(offline, stream.weights, stream.lag_frames)
    return ssa, accuracy_against_offline(out, ref, offline.model)


def main() -> None:
    trial = load_trial(trial_path())
    offline = run_ida(trial, methods=("cfp",))
    stream = StreamingIDA.from_calibration(trial, window_s=2.0, lag_frames=LAG_FRAMES)
    runs = [stream.replay(trial, progress=False) for _ in range(REPEATS)]
    out = runs[0]
    ms = np.array([1000.0 * r["compute_s"] for r in runs])  # (repeats, frames), wall time
    cpu = np.array([1000.0 * r["cpu_s"] for r in runs])  # CPU time of the thread (no preemption)
    stage = np.array([np.median(1000.0 * r["stage_s"], axis=0) for r in runs]).min(axis=0)
    ssa, same = _accuracy(out, offline, stream)
    period_ms = 1000.0 / stream.rate_hz
    rep = {
        "n_frames": int(ms.shape[1]),
        "compute_ms_p50": float(np.percentile(ms, 50, axis=1).min()),
        "compute_ms_p99": float(np.percentile(ms, 99, axis=1).min()),
        "compute_ms_max": float(ms.max(axis=1).min()),
        "compute_ms_p99_each_replay": [float(x) for x in np.percentile(ms, 99, axis=1)],
        "cpu_ms_p50": float(np.percentile(cpu, 50, axis=1).min()),
        "cpu_ms_p99": float(np.percentile(cpu, 99, axis=1).min()),
        "stage_ms_p50": dict(zip(STAGES, map(float, stage))),
        "gn_steps_mean": float(out["gn_steps"].mean()),
        "lag_ms": 1000.0 * stream.lag_s,
        "torque_rmse_pct_of_range": ssa,
        "torque_rmse_pct_of_range_max": max(ssa.values()),
        "torque_rmse_pct_of_range_same_filter": same,
        "torque_rmse_pct_of_range_same_filter_max": max(same.values()),
        "load_average": list(os.getloadavg()),
    }
    rep["headroom_p99_at_100hz"] = period_ms / rep["compute_ms_p99"]
    print(f"{rep['n_frames']} frames; lag {rep['lag_ms']:.0f} ms (target ≤ 50 ms); load average "
          f"{rep['load_average'][0]:.1f} on {os.cpu_count()} cores")
    print(f"compute per frame: p50 {rep['compute_ms_p50']:.3f} ms, p99 {rep['compute_ms_p99']:.3f} ms "
          "(target ≤ 1 ms); "
          f"frame period / p99 = {rep['headroom_p99_at_100hz']:.1f}×")
    print("p99 of each replay (wall, ms): " + ", ".join(f"{x:.2f}" for x in rep["compute_ms_p99_each_replay"]))
    print(f"CPU time per frame (without the time other processes held the core): p50 {rep['cpu_ms_p50']:.3f} ms, "
          f"p99 {rep['cpu_ms_p99']:.3f} ms; wall / CPU at p99 = {rep['compute_ms_p99'] / rep['cpu_ms_p99']:.1f}×")
    total = sum(stage)
    print("stages (p50): " + ", ".join(f"{k} {v:.3f} ms ({100 * v / total:.0f} %)" for k, v in zip(STAGES, stage)))
    print(f"torque RMSE, % of range, max: {rep['torque_rmse_pct_of_range_max']:.1f} against the SSA chain, "
          f"{rep['torque_rmse_pct_of_range_same_filter_max']:.1f} against the same-filter chain (target ≤ 5)")
    for k in ssa:
        print(f"  {k:10s} {ssa[k]:5.1f}  {same[k]:5.1f}")
    rep["lag_scan_max_pct_of_range"] = {f"{rep['lag_ms']:.0f}": {
        "ssa": rep["torque_rmse_pct_of_range_max"], "same_filter": rep["torque_rmse_pct_of_range_same_filter_max"]}}
    for lag in (3, 8, 10):
        other = StreamingIDA(stream.subject, trial, plate_of_side=stream.plate_of_side, lag_frames=lag,
                             double_support_s=stream._ds_prior_s)
        o = other.replay(trial, progress=False)
        a, b = _accuracy(o, offline, other)
        rep["lag_scan_max_pct_of_range"][f"{1000.0 * other.lag_s:.0f}"] = {"ssa": max(a.values()),
                                                                            "same_filter": max(b.values())}
        print(f"lag {1000.0 * other.lag_s:.0f} ms: torque RMSE max {max(a.values()):.1f} % (SSA chain), "
              f"{max(b.values()):.1f} % (same filter)")
    # ẍ from a longer one-sided quadratic fit (8 past frames), same lag: less noise, some bias
    var = StreamingIDA(stream.subject, trial, plate_of_side=stream.plate_of_side, lag_frames=LAG_FRAMES,
                       acc_past_frames=8, acc_order=2, double_support_s=stream._ds_prior_s)
    a, b = _accuracy(var.replay(trial, progress=False), offline, var)
    rep["acc_fit_past8_order2_max_pct_of_range"] = {"ssa": max(a.values()), "same_filter": max(b.values()),
                                                     "ssa_sagittal": max(v for k, v in a.items() if k.endswith("_y"))}
    print(f"z̈ from an 8-past-frame quadratic (lag {1000.0 * var.lag_s:.0f} ms): "
          f"torque RMSE max {max(a.values()):.1f} % "
          f"(SSA chain), {max(b.values()):.1f} % (same filter)")
    write_results("benchmarks_realtime", rep)


if __name__ == "__main__":
    main()
