"""The committed headline numbers of the forward-dynamics chapter (results/fdyn.json) are
reproduced by the library (a cheap subset: the windows, one stride's PD run at 1 ms, the 10 ms
open-loop times).  ``stride_sim_seconds`` is a wall time and is not checked."""

import math

import pytest

from gaitlib.simulation import tracking as sim
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.book.results import read_results
from gaitlib.core.formatting import rounded


@pytest.fixture(scope="module")
def res() -> dict:
    return read_results("fdyn")


@pytest.fixture(scope="module")
def ida(trial):
    return run_ida(trial, methods=("cfp", "cfp1", "sta"), support_clamp=False)  # the thesis's STA, as the chapter


@pytest.fixture(scope="module")
def windows(ida):
    return sim.stride_windows(ida, method="cfp")


def test_windows(res, windows):
    assert res["n_windows"] == len(windows) >= 3
    assert res["windows"] == [{"side": w.side, "start_s": w.start_s, "end_s": w.end_s} for w in windows]


def test_pd_at_1ms_on_the_first_stride(res, ida, windows):
    inputs = sim.window_inputs(ida, windows[0], 1e-3, ("cfp",))["cfp"]
    run = sim.simulate(ida.model, inputs, controlled=True, step_s=1e-3)
    assert run.completed
    ref = res["pd_per_window_1ms"][0]
    got = rounded({**run.max_error(), **run.max_effort()})
    for key in ("position_m", "angle_rad", "force_N", "torque_Nm"):
        assert got[key] == pytest.approx(ref[key], rel=1e-4)
    # the thesis's orders of magnitude (Figs. 4.19-4.20) and a negligible share of the inputs
    assert res["pd_max_error"]["position_m"] < 1e-5 and res["pd_max_error"]["angle_rad"] < 1e-4
    assert res["pd_max_effort"]["force_N"] < 1e-2 and res["pd_max_effort"]["torque_Nm"] < 1e-2


def test_open_loop_at_10ms(res, ida, windows):
    runs = []
    for w in windows:
        inputs = sim.window_inputs(ida, w, 1e-2, ("cfp",))["cfp"]
        runs.append(sim.simulate(ida.model, inputs, step_s=1e-2))
    times = sim.open_loop_times(runs)
    assert times["median_to_angle_s"] == pytest.approx(res["open_loop_time_to_1deg_s"]["10ms"], abs=1e-9)
    assert res["open_loop_time_to_1deg_s"]["10ms"] < res["open_loop_time_to_1deg_s"]["1ms"]


def test_ablation_ordering(res):
    eff = res["ablation_pd_max_effort"]
    assert eff["raw_plates"]["force_N"] > 100 * eff["cfp"]["force_N"]
    assert eff["raw_plates"]["torque_Nm"] > 100 * eff["cfp"]["torque_Nm"]
    t = res["ablation_open_loop_time_to_1deg_s"]
    assert t["raw_plates"] < t["cfp"]
    assert math.isfinite(res["stride_sim_seconds"])  # present; its value is a wall time, not checked


def test_pelvis_driven_open_loop_at_10ms(res, ida, windows):
    """The unshared IDA on the pelvis, 10 ms, two-stride windows: reproduced, and it keeps the
    motion far longer than the feet-driven CFP runs (the chapter's explanation of the gap)."""
    runs = sim.run_pelvis_driven(ida, windows, 1e-2)
    times = sim.open_loop_times(runs, stride_s=[w.duration_s for w in windows])
    assert times["median_to_angle_s"] == pytest.approx(res["open_loop_time_to_1deg_s_pelvis_driven"]["10ms"], abs=1e-9)
    assert res["open_loop_time_to_1deg_s_pelvis_driven"]["1ms"] > 4 * res["open_loop_time_to_1deg_s"]["1ms"]
    assert res["open_loop_growth_rate_per_s_pelvis_driven"] < res["open_loop_growth_rate_per_s"]["median_lab"] / 2
