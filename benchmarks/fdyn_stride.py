"""Forward dynamics of one stride's duration (1.13 s) of the trial model, nv = 27.

Problem: the 8-segment trial model (55.33 kg, 1.72 m; free-flyer root + 7 spherical joints)
under gravity, standing on a vertical spring–damper ground under heels and toes, with a PD
on all 27 DOF (as the thesis's controller, which also drives the root: 3 linear + angular
actuators) tracking a slow sway of the reference posture, plus smooth synthetic joint torques.  Integrated with

* the thesis's implicit trapezoidal rule (h = 1 ms, Newton–Raphson, analytic tangent),
* explicit RK4 on the manifold (h = 1 ms; beyond its stability limit here: the contact
  damping on a 0.76 kg foot gives an eigenvalue ≈ −5000 s⁻¹, so it is reported as diverged),
* ``scipy.integrate.solve_ivp`` RK45 and Radau (rtol 1e-6, atol 1e-8, analytic Jacobian
  for Radau) through :func:`gaitlib.simulation.fdyn.solve_ivp_manifold`.

Times are printed as ratios to the trapezoidal run and to a bare loop of the same number of
``pin.computeRNEADerivatives`` calls (the C++ work the trapezoidal rule cannot avoid), so they
mean the same on any machine.  Target: trapezoidal ≤ 5 s on 2 cores.

Run: ``.venv/bin/python benchmarks/fdyn_stride.py``
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from gaitlib.simulation import fdyn
from gaitlib.body.anthropometry import bsp_trial, trial_geometry
from gaitlib.body.model import build_trial_model, reference_configuration

STRIDE_S = 1.13
DT_S = 1e-3
FEET = ("E_heel_r", "E_toe_r", "E_heel_l", "E_toe_l")


def build_problem() -> tuple[fdyn.ForwardDynamicsProblem, np.ndarray, pin.Model]:
    geo = trial_geometry(1.72)
    model = build_trial_model(bsp_trial(55.33, 1.72, geometry=geo), geometry=geo)
    q_stand = reference_configuration(model, root_position_m=(0.0, 0.0, 1.0))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_stand)
    sole = min(data.oMf[model.getFrameId(f)].translation[2] for f in FEET)
    ground = fdyn.VerticalSpringDamperGround(model, FEET, stiffness_N_per_m=5e4, damping_Ns_per_m=2e3,
                                             ground_height_m=sole + 0.003)  # fmt: skip
    rng = np.random.default_rng(0)
    nv = model.nv
    joint = np.r_[np.zeros(6), np.ones(nv - 6)]
    amp, w, ph = 0.03 * joint * rng.uniform(0.3, 1.0, nv), rng.uniform(2.0, 6.0, nv), rng.uniform(0, 2 * np.pi, nv)

    def reference(t: float) -> tuple[np.ndarray, np.ndarray]:
        s = amp * (np.sin(w * t + ph) - np.sin(ph))  # starts at the standing posture
        return pin.integrate(model, q_stand, s), amp * w * np.cos(w * t + ph)  # v_ref ≈ ṡ

    tau_amp = 0.2 * fdyn.dof_masses(model) * joint

    def torque(t: float) -> np.ndarray:
        return tau_amp * np.sin(5.0 * t + ph)

    pd = fdyn.PDController(model, reference, kp=np.full(nv, 3000.0), kd=np.full(nv, 60.0))
    problem = fdyn.ForwardDynamicsProblem(model, torque=torque, external_forces=ground, controller=pd)
    return problem, q_stand, model


def main() -> None:
    problem, q0, model = build_problem()
    v0 = np.zeros(model.nv)
    t = np.arange(0.0, STRIDE_S + DT_S / 2, DT_S)
    print(f"trial model: nq = {model.nq}, nv = {model.nv}; {t.size - 1} steps of {DT_S * 1e3:g} ms "
          f"({STRIDE_S} s)")  # fmt: skip

    trap = fdyn.integrate_trapezoidal(problem, q0, v0, t)
    n_calls = int(trap.n_rhs)
    rng = np.random.default_rng(1)
    qs = pin.integrate(model, q0, rng.normal(0, 0.1, model.nv))
    vs, a_s = rng.normal(0, 1, model.nv), rng.normal(0, 1, model.nv)
    data = model.createData()
    start = time.perf_counter()
    for _ in range(n_calls):
        pin.computeRNEADerivatives(model, data, qs, vs, a_s)
    bare = time.perf_counter() - start

    runs = [trap]
    try:
        runs.append(fdyn.integrate_rk4(problem, q0, v0, t))
    except fdyn.IntegrationError as exc:  # stiff contact damping on the light feet
        rk4_failure = f"rk4 at {DT_S * 1e3:g} ms diverged at t = {exc.t_s:.3f} s (step {exc.step})"
    else:
        rk4_failure = ""
    t_out = t[::10]
    rk45 = fdyn.solve_ivp_manifold(problem, q0, v0, t_out, method="RK45", rtol=1e-6, atol=1e-8)
    radau = fdyn.solve_ivp_manifold(problem, q0, v0, t_out, method="Radau", rtol=1e-6, atol=1e-8)
    runs += [rk45, radau]

    def gap(traj: fdyn.Trajectory) -> float:
        return float(np.abs(pin.difference(model, traj.q[-1], trap.q[-1])).max())

    fz = problem.external_forces.vertical_forces(trap.q[-1], trap.v[-1]).sum()  # type: ignore[union-attr]
    print(f"\ntrapezoidal : {trap.wall_time_s:6.2f} s  (target ≤ 5 s); Newton iterations/step mean "
          f"{trap.mean_newton_iterations:.2f}, max {trap.newton_iterations.max()}; "
          f"{trap.wall_time_s / (t.size - 1) * 1e3:.3f} ms/step")  # fmt: skip
    print(f"  = {trap.wall_time_s / bare:5.1f} × a bare loop of its {n_calls} computeRNEADerivatives calls "
          f"({bare:.3f} s)")  # fmt: skip
    print(f"  end state: root z = {trap.q[-1][2]:.4f} m, ΣF_z = {fz:.1f} N "
          f"(m g = {pin.computeTotalMass(model) * 9.81:.1f} N)")  # fmt: skip
    print(f"\n{'method':<12} {'wall s':>7} {'÷ trap':>7} {'RHS evals':>10} {'|Δq| vs trap':>13}")
    for tr in runs:
        extra = f"  {tr.info}" if tr.info else ""
        print(f"{tr.method:<12} {tr.wall_time_s:7.2f} {tr.wall_time_s / trap.wall_time_s:7.2f} {tr.n_rhs:10d} "
              f"{gap(tr):13.1e}{extra}")  # fmt: skip
    if rk4_failure:
        print(rk4_failure)


if __name__ == "__main__":
    main()
