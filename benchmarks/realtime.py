"""Streaming IDA on the real trial: per-frame compute (p50, p99) and its split over the
stages, the algorithmic lag, and joint-torque accuracy against the offline chain.

Issue #15 targets: compute ≤ 1 ms per frame on 2 cores (10× headroom at 100 Hz), lag
≤ 50 ms, RMSE ≤ 5 % of each joint component's range.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/realtime.py``

The stream is calibrated on the first 3 s (subject model, plate of each foot, double-support
duration, and its filter: one lagged linear filter per coordinate fitted to the offline
smoothing of that window, :func:`gaitlib.apps.streaming.calibrated_filter_weights`) and is then fed
all frames as fast as it can; the whole replay is timed five times and each percentile is the
minimum of the five (wall time per push; on a shared machine it is inflated by the others'
load, recorded as ``load_average``; ``compute_ms_p99_each_replay`` keeps every replay's p99,
the ones the scheduler interrupted included). ``cpu_ms_p50``/``cpu_ms_p99`` are the same
percentiles of the thread's CPU time per push: the wall time less the time the scheduler
gave the core to other processes. Accuracy is reported against two offline references on the
same frames, over all frames and over those after the calibration window (``_after_window``):

* ``torque_rmse_pct_of_range``: the offline chain as the chapters run it (SSA on the
  markers, SSA on z, smoothing splines: zero-phase);
* ``torque_rmse_pct_of_range_same_filter``: the offline chain with the stream's own filter in
  place of SSA + splines (:func:`gaitlib.apps.streaming.offline_local_fit_torques`): what
  streaming itself costs (one Gauss–Newton step, causal phases, predicted toe offs).

``local_fit`` repeats the accuracy with the Savitzky–Golay local fit of the same lag (the
filter before calibration), ``lag_scan_max_pct_of_range`` both filters at 30, 80 and 100 ms.
Records ``results/benchmarks_realtime.json``.
"""

from __future__ import annotations

import os

import numpy as np

from gaitlib.io.data import trial_path
from gaitlib.io.trial import load_trial
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.apps.streaming import STAGES, StreamingIDA, accuracy_against_offline, offline_local_fit_torques
from gaitlib.book.results import write_results

LAG_FRAMES = 5
REPEATS = 5
WINDOW_S = 3.0


def _accuracy(out, offline, stream, window_s: float) -> dict:
    """Per-component RMSE (% of range) of a replay against the SSA chain, over all frames and
    after the calibration window, and against the same-filter chain."""
    after = out["t_s"] >= offline.trial.time_s[0] + window_s
    held = accuracy_against_offline({k: v[after] for k, v in out.items()}, offline.torques["cfp"], offline.model)
    ref = offline_local_fit_torques(offline, stream.weights, stream.lag_frames)
    return {"ssa": accuracy_against_offline(out, offline.torques["cfp"], offline.model), "after_window": held,
            "same_filter": accuracy_against_offline(out, ref, offline.model)}


def main() -> None:
    trial = load_trial(trial_path())
    offline = run_ida(trial, methods=("cfp",))
    stream = StreamingIDA.from_calibration(trial, window_s=WINDOW_S, lag_frames=LAG_FRAMES)
    runs = [stream.replay(trial, progress=False) for _ in range(REPEATS)]
    out = runs[0]
    ms = np.array([1000.0 * r["compute_s"] for r in runs])  # (repeats, frames), wall time
    cpu = np.array([1000.0 * r["cpu_s"] for r in runs])  # CPU time of the thread (no preemption)
    stage = np.array([np.median(1000.0 * r["stage_s"], axis=0) for r in runs]).min(axis=0)
    acc = _accuracy(out, offline, stream, WINDOW_S)
    ssa, same = acc["ssa"], acc["same_filter"]
    period_ms = 1000.0 / stream.rate_hz
    rep = {
        "filter": "calibrated",
        "calibration_window_s": WINDOW_S,
        "filter_past_frames": stream.past_frames,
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
        "torque_rmse_pct_of_range_after_window": acc["after_window"],
        "torque_rmse_pct_of_range_after_window_max": max(acc["after_window"].values()),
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
    print(f"calibrated filter ({stream.past_frames} past frames): torque RMSE, % of range, max "
          f"{rep['torque_rmse_pct_of_range_max']:.2f} against the SSA chain "
          f"({rep['torque_rmse_pct_of_range_after_window_max']:.2f} after the calibration window), "
          f"{rep['torque_rmse_pct_of_range_same_filter_max']:.2f} against the same-filter chain (target ≤ 5)")
    for k in ssa:
        print(f"  {k:10s} {ssa[k]:5.2f}  {acc['after_window'][k]:5.2f}  {same[k]:5.2f}")
    sg = StreamingIDA.from_calibration(trial, window_s=WINDOW_S, lag_frames=LAG_FRAMES, filter="local_fit")
    a = _accuracy(sg.replay(trial, progress=False), offline, sg, WINDOW_S)
    rep["local_fit"] = {"torque_rmse_pct_of_range_max": max(a["ssa"].values()),
                        "torque_rmse_pct_of_range_after_window_max": max(a["after_window"].values()),
                        "torque_rmse_pct_of_range_same_filter_max": max(a["same_filter"].values()),
                        "torque_rmse_pct_of_range": a["ssa"]}
    print(f"local polynomial fit (cubic, {sg.past_frames} past frames): max {max(a['ssa'].values()):.2f} % (SSA chain), "
          f"{max(a['same_filter'].values()):.2f} % (same filter)")
    scan = {f"{rep['lag_ms']:.0f}": {"calibrated": rep["torque_rmse_pct_of_range_max"],
                                     "local_fit": rep["local_fit"]["torque_rmse_pct_of_range_max"]}}
    for lag in (3, 8, 10):
        row = {}
        for filt in ("calibrated", "local_fit"):
            other = StreamingIDA.from_calibration(trial, window_s=WINDOW_S, lag_frames=lag, filter=filt)
            out_lag = other.replay(trial, progress=False)  # against the SSA chain only (no same-filter solve)
            row[filt] = max(accuracy_against_offline(out_lag, offline.torques["cfp"], offline.model).values())
        scan[f"{1000.0 * other.lag_s:.0f}"] = row
        print(f"lag {1000.0 * other.lag_s:.0f} ms: torque RMSE max {row['calibrated']:.2f} % (calibrated), "
              f"{row['local_fit']:.2f} % (local fit)")
    rep["lag_scan_max_pct_of_range"] = scan
    write_results("benchmarks_realtime", rep)


if __name__ == "__main__":
    main()
