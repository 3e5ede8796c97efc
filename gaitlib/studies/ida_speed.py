"""The IDA step timed against a bare ``pinocchio.rnea`` loop in the same process (the speed
section of chapter 03 and ``benchmarks/ida_speed.py``)."""

from __future__ import annotations

import pinocchio as pin

from gaitlib.kinetics.inverse_dynamics import inverse_dynamics, joint_torques
from gaitlib.kinetics.pipeline import TrialIDA

__all__ = [
    "ida_speed_ratio",
]


def ida_speed_ratio(res: TrialIDA, *, repeats: int = 3, method: str | None = None,
                    clock=None) -> dict[str, float]:
    """Time the IDA step a user runs against a bare ``pinocchio.rnea`` loop over the same
    frames, same process (best of ``repeats`` each).

    Timings: the bare loop; :func:`gaitlib.kinetics.inverse_dynamics.inverse_dynamics` alone (G̃ and T̃m);
    the whole step as :func:`run_ida` and ``gaitlib ida`` do it after the sharing —
    ``inverse_dynamics`` followed by :func:`gaitlib.kinetics.inverse_dynamics.joint_torques` with the foot
    wrenches of ``method`` (default: the first sharing method of ``res``) and the IDA's own
    ``RNEA(q, v, a)`` passed in (``motion_torques``); the same step with ``joint_torques``'s
    defaults alone (closed form, recomputing that RNEA); and with the per-frame ``fext`` path
    (``closed_form=False``).

    Returns
    -------
    dict
        ``{"bare_rnea_s", "ida_s", "ratio", "ida_torques_s", "ida_torques_ratio",
        "ida_torques_closed_form_s", "ida_torques_closed_form_ratio", "ida_torques_per_frame_s",
        "ida_torques_per_frame_ratio"}`` (times in s of ``clock``, default the wall clock
        ``time.perf_counter``, e.g. ``time.process_time`` for CPU time on a loaded machine,
        and their ratios to the bare loop; for benchmarks, not tests).
    """
    import time

    clock = time.perf_counter if clock is None else clock

    m, mo = res.model, res.motion
    feet = res.sharing[method or next(iter(res.sharing))].feet
    d = m.createData()

    def bare() -> None:
        for k in range(len(mo.t_s)):
            pin.rnea(m, d, mo.q[k], mo.v[k], mo.a[k])

    def ours() -> None:
        inverse_dynamics(m, mo)

    def step() -> None:  # what run_ida does
        ida = inverse_dynamics(m, mo)
        joint_torques(m, mo, feet, motion_torques=ida.tau_tilde)

    def step_closed_form() -> None:
        inverse_dynamics(m, mo)
        joint_torques(m, mo, feet)

    def step_per_frame() -> None:
        inverse_dynamics(m, mo)
        joint_torques(m, mo, feet, closed_form=False)

    best = {}
    for name, fn in (("bare_rnea_s", bare), ("ida_s", ours), ("ida_torques_s", step),
                     ("ida_torques_closed_form_s", step_closed_form), ("ida_torques_per_frame_s", step_per_frame)):
        times = []
        for _ in range(repeats):
            t0 = clock()
            fn()
            times.append(clock() - t0)
        best[name] = min(times)
    best["ratio"] = best["ida_s"] / best["bare_rnea_s"]
    for key in ("ida_torques", "ida_torques_closed_form", "ida_torques_per_frame"):
        best[f"{key}_ratio"] = best[f"{key}_s"] / best["bare_rnea_s"]
    return best
