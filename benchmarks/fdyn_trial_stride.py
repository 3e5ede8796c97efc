"""One stride of the real trial (1.129 s, the second CFP stride of notebooks/05_fdyn) driven by
its CFP inverse dynamics with the thesis's PD, 27-DOF trial model.

* the thesis's implicit trapezoidal rule, h = 1 ms (Newton–Raphson, analytic RNEA tangent),
  with the PD's backward-difference rate (Eq. (4.15), as the chapter) and with the continuous
  rate (v_ref − v) that ``solve_ivp`` needs;
* ``scipy.integrate.solve_ivp`` RK45 and Radau (rtol 1e-6, atol 1e-9) on the same problem with
  the continuous PD, outputs every 10 ms (inputs interpolated linearly between the 1 ms samples).

Printed: wall times as ratios to the trapezoidal run, Newton iterations per step, right-hand-side
evaluations, and the largest difference to the measured motion.  Target: trapezoidal ≤ 5 s on 2
cores.  Run: ``.venv/bin/python benchmarks/fdyn_trial_stride.py``
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from gaitlib.simulation import fdyn
from gaitlib.simulation import tracking as sim
from gaitlib.io.data import trial_path
from gaitlib.io.trial import load_trial
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.book.results import write_results


def main() -> None:
    start = time.perf_counter()
    res = run_ida(load_trial(trial_path()), methods=("cfp", "cfp1", "sta"))
    window = sim.stride_windows(res, method="cfp")[1]
    inputs = sim.window_inputs(res, window, 1e-3, ("cfp",))["cfp"]
    setup = time.perf_counter() - start
    model = res.model
    print(f"stride {window.side} {window.start_s:.3f}–{window.end_s:.3f} s, {inputs.t_s.size - 1} steps of 1 ms; "
          f"IDA + resampling {setup:.1f} s")  # fmt: skip

    trap = sim.simulate(model, inputs, controlled=True)
    ref = sim.measured_reference(model, inputs.measured)
    kp = fdyn.THESIS_KP_PER_KG * fdyn.dof_masses(model)
    runs = {"trapezoidal, PD Eq. 4.15": trap.trajectory}
    pd_c = fdyn.PDController(model, ref, kp=kp, kd=kp * fdyn.THESIS_TD_S, derivative="velocity")
    prob = sim.build_problem(model, inputs, controller=pd_c)
    q0, v0 = inputs.measured.q[0], inputs.measured.v[0]
    runs["trapezoidal, PD v_ref − v"] = fdyn.integrate_trapezoidal(prob, q0, v0, inputs.t_s)
    t_out = inputs.t_s[::10]
    for method in ("RK45", "Radau"):
        pd_m = fdyn.PDController(model, ref, kp=kp, kd=kp * fdyn.THESIS_TD_S, derivative="velocity")
        p = sim.build_problem(model, inputs, controller=pd_m)
        runs[f"solve_ivp {method}"] = fdyn.solve_ivp_manifold(p, q0, v0, t_out, method=method, rtol=1e-6, atol=1e-9)

    base = trap.trajectory.wall_time_s
    print(f"\ntrapezoidal (chapter's run): {base:.2f} s (target ≤ 5 s), "
          f"{base / (inputs.t_s.size - 1) * 1e3:.2f} ms/step; Newton iterations/step mean "
          f"{trap.trajectory.mean_newton_iterations:.2f}, max {trap.trajectory.newton_iterations.max()}")  # fmt: skip
    print(f"\n{'run':<28} {'wall s':>7} {'÷ trap':>7} {'RHS evals':>10} {'Newton/step':>12} {'max |Δq| vs measured':>22}")
    for name, tr in runs.items():
        idx = np.searchsorted(inputs.t_s, tr.t_s - 1e-9)
        err = max(float(np.abs(pin.difference(model, qs, inputs.measured.q[k])).max()) for qs, k in zip(tr.q, idx))
        newton = f"{tr.mean_newton_iterations:.2f}" if tr.newton_iterations.size else "—"
        print(f"{name:<28} {tr.wall_time_s:7.2f} {tr.wall_time_s / base:7.2f} {tr.n_rhs:10d} {newton:>12} {err:22.1e}")
    write_results("benchmarks_fdyn", {
        "stride_sim_seconds": base, "steps": int(inputs.t_s.size - 1),
        "newton_iterations_mean": float(trap.trajectory.mean_newton_iterations),
        "newton_iterations_max": int(trap.trajectory.newton_iterations.max()),
        "ratio_vs_trapezoidal": {name: tr.wall_time_s / base for name, tr in runs.items()},
    })


if __name__ == "__main__":
    main()
