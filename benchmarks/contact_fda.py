"""Forward-dynamics identification of the contact model (thesis Sections 6.2.2 / 6.3.2) and its cost.

The right foot's longest clean stance is simulated at 1 ms on its contact model, driven by the IDA
ankle wrench and kept on the captured motion by the EKF; CMA-ES (pycma, seeded) tunes the
normal-model parameters of its four spheres and z′ from the IDA-approach optimum, objective
h = (0,0,1,1,1,0) NRMSE between plate and contact wrench at the ankle (Eq. 6.15–6.16); candidates of
a generation are spread over a ProcessPoolExecutor. Each simulation is one call of the compiled
CasADi EKF step's mapaccum (gaitlib.contact.foot_casadi via gaitlib.contact.foot_contact.simulate_ekf_compiled,
tens of ms); the reference gaitlib.contact.foot_contact.simulate_ekf (Pinocchio ABA + finite-difference F
in Python, seconds) is timed in the same run for the ratio and compared for agreement.

Timed as a user runs it, in this order: setup (trial → IDA → contact kinematics → stance), code
generation + gcc of the EKF step (into a fresh cache folder, so the compilation is counted), the
CMA-ES run (pool start-up included). Then, outside that time: one simulation profiled, the
reference timing, the Q tuning, open-loop/PD drift and the held-out stances. Results go to
results/benchmarks_contact.json under "fda" (other keys kept). Machine load (os.getloadavg) is
recorded: timings on a shared machine are inflated by it.

Run: .venv/bin/python benchmarks/contact_fda.py [n_workers] [max_evaluations]     (default 2 10000)
     .venv/bin/python benchmarks/contact_fda.py --pd   (adds the PD run only, other results kept)
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import atexit  # noqa: E402
import cProfile  # noqa: E402
import pstats  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from gaitlib.contact import spheres as C
from gaitlib.contact import foot_casadi as FK
from gaitlib.contact import foot_contact as FC
from gaitlib.io.data import trial_path
from gaitlib.io.trial import load_trial
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.book.results import read_results, write_results

ROOT = Path(__file__).resolve().parents[1]

#: cProfile functions → parts of one compiled simulation.
_PARTS = {"Function_call": "compiled EKF stance (CasADi mapaccum, C)", "_z_of": "measured z (pinocchio log3)",
          "__init__": "measurement spline (scipy CubicSpline)", "reset": "contact memory at the start",
          "_series": "ankle wrench on the grid", "nrmse": "NRMSE (Eq. 6.16)"}


def _min_time(fun, repeat: int = 3) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fun()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _profile_one(problem: FC.FDAProblem, x: np.ndarray, repeat: int = 5) -> dict:
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(repeat):
        problem.objective(x[None])
    prof.disable()
    stats = pstats.Stats(prof)
    parts, total = {}, 0.0
    for (_fname, _line, func), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():
        if func == "objective":
            total = ct / repeat
        key = _PARTS.get("Function_call" if "Function_call" in func else func)
        if key and (func != "__init__" or "_cubic" in _fname):
            parts[key] = parts.get(key, 0.0) + ct / repeat
    parts["other Python"] = total - sum(parts.values())
    return parts


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its finished, joined children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main(workers: int = 2, evals: int = 10000, side: str = "right") -> None:
    load_start = os.getloadavg()
    if "GAITLIB_CASADI_CACHE" not in os.environ:   # a fresh cache, so that the compilation is timed
        fresh = tempfile.mkdtemp(prefix="gaitlib-casadi-bench-")
        os.environ["GAITLIB_CASADI_CACHE"] = fresh
        atexit.register(shutil.rmtree, fresh, ignore_errors=True)
    # ---- the identification as a user runs it: setup + compile + CMA-ES -------------------
    t_all, cpu_all = time.perf_counter(), _cpu_s()
    tc = C.prepare_trial(run_ida(load_trial(trial_path()), methods=("cfp", "cfp1", "sta"), support_clamp=False))
    out = read_results("benchmarks_contact")
    ida_fit = C.Identification.from_record(out["normal_fit"]["fit"])
    st = FC.stance(tc, side)
    problem = FC.FDAProblem(st, FC.fda_layout(side))
    x0 = FC.ida_start(ida_fit, side)
    setup_s = time.perf_counter() - t_all
    ekf = FK.compiled_ekf_step(len(problem.layout.spheres))
    compile_s = ekf.compile_seconds
    t_fit, cpu_fit = time.perf_counter(), _cpu_s()
    with ProcessPoolExecutor(workers) as ex:
        fit = FC.fda_identify(problem, max_evaluations=evals, seed=1, x0=x0, executor=ex, chunks=workers)
    fit_wall_s = time.perf_counter() - t_fit
    identification_s = time.perf_counter() - t_all
    fit_cpu_s, identification_cpu_s = _cpu_s() - cpu_fit, _cpu_s() - cpu_all
    load_fit = os.getloadavg()
    # ---- one simulation: cost, parts, the reference ----------------------------------------
    one_s, run0 = _min_time(lambda: problem.simulate(x0))
    parts = _profile_one(problem, x0)
    sph0 = problem.spheres(x0)
    ref_s, ref0 = _min_time(lambda: FC.simulate_ekf(st, sph0))
    agreement = {"position_m": float(np.abs(ref0.x[:, :3] - run0.x[:, :3]).max()),
                 "angle_rad": float(np.abs(ref0.x[:, 3:6] - run0.x[:, 3:6]).max()),
                 "velocity": float(np.abs(ref0.x[:, 6:] - run0.x[:, 6:]).max()),
                 "wrench_N_Nm": float(np.abs(ref0.wrench - run0.wrench).max()),
                 "reference_fd_step": 1e-6}
    e0 = problem.errors(x0[None])[0]
    tuning = []
    for qz, qw in ((1e-4, 1e2), (1e-3, 1e3), (1e-2, 1e4), (1e-1, 1e5)):
        q_diag = (qz,) * 6 + (qw,) * 6
        try:
            tuning.append({"Q_z": qz, "Q_w": qw, **FC.run_scores(st, FC.simulate_ekf_compiled(st, sph0, Q_diag=q_diag))})
        except Exception as exc:  # noqa: BLE001 - a diverged filter is a result of the tuning
            tuning.append({"Q_z": qz, "Q_w": qw, "failed": str(exc)})
    drift = FC.open_loop_drift(st, sph0)
    drift_pd = FC.open_loop_drift(st, sph0, controller="pd")
    best = problem.simulate(fit.x)
    z, _, w = best.at_frames(st.t_s)
    zm = st.measured_z()
    pos_mm = 1000 * np.sqrt(np.mean((z[:, :3] - zm[:, :3]) ** 2, axis=0))
    ang_deg = np.degrees(np.sqrt(np.mean((z[:, 3:] - zm[:, 3:]) ** 2, axis=0)))
    rmse = np.sqrt(np.mean((w - st.plate) ** 2, axis=0))
    e = C.nrmse(st.plate, w)
    held = []
    train = max(FC.clean_stances(tc, side), key=len)
    for s in C.SIDES:
        for run in FC.clean_stances(tc, s):
            if s == side and run[0] == train[0]:
                continue
            sth = FC.stance(tc, s, run)
            per = FC.fda_layout(side).unpack(fit.x[None])[side][0]
            dz = float(FC.fda_layout(side).z_offsets(fit.x[None])[side][0])
            try:
                r = FC.simulate_ekf_compiled(sth, sth.spheres(per, dz))
                eh = C.nrmse(sth.plate, r.at_frames(sth.t_s)[2])
                held.append({"side": s, "start_s": float(sth.t_s[0]), "end_s": float(sth.t_s[-1]),
                             "nrmse": dict(zip(C.COMPONENTS, map(float, eh)))})
            except Exception as exc:  # noqa: BLE001 - a diverged held-out run is a result
                held.append({"side": s, "start_s": float(sth.t_s[0]), "failed": str(exc)})
    stop = "budget" if "maxfevals" in fit.stop else "converged (" + ", ".join(sorted(fit.stop)) + ")"
    n_steps = len(run0.t_s) - 1
    out["fda"] = {
        "side": side, "stance_s": [float(st.t_s[0]), float(st.t_s[-1])], "workers": workers,
        "Q_diag": list(FC.EKF_Q_DEFAULT), "R_diag": list(FC.R_DIAG), "step_s": 1e-3,
        "seconds": identification_s, "evaluations": fit.evaluations, "max_evaluations": evals,
        "identification_parts_s": {"setup (trial, IDA, contact kinematics, stance)": setup_s,
                                   "code generation + gcc (EKF step)": compile_s,
                                   "CMA-ES incl. pool start-up": fit_wall_s},
        "compile_s": compile_s, "simulation": "compiled CasADi EKF step (gaitlib.contact.foot_casadi), mapaccum",
        "one_simulation_s": one_s, "steps": n_steps, "seconds_per_step": one_s / n_steps,
        "reference_one_simulation_s": ref_s, "speedup_vs_reference": ref_s / one_s,
        "reference_agreement_max_abs": agreement,
        "newton_iterations_per_step": float(run0.iterations.mean()),
        "profile_cumulative_s": parts,
        "seconds_per_evaluation_in_fit": fit_wall_s * workers / max(fit.evaluations, 1),
        "cpu_seconds": {"identification": identification_cpu_s, "cma_es": fit_cpu_s,
                        "per_evaluation_in_fit": fit_cpu_s / max(fit.evaluations, 1),
                        "note": "user + system of all processes; / workers = the wall time on idle cores"},
        "load_average_1_5_15": {"start": list(load_start), "after_fit": list(load_fit)},
        "start": {"x": x0.tolist(), "nrmse": dict(zip(C.COMPONENTS, map(float, e0))),
                  "scores": FC.run_scores(st, run0)},
        "q_tuning": tuning, "open_loop": drift, "pd": drift_pd,
        "fit": fit.to_record(),
        "kinematics_rmse": {"position_mm": pos_mm.tolist(), "angle_deg": ang_deg.tolist()},
        "wrench_nrmse": dict(zip(C.COMPONENTS, map(float, e))),
        "wrench_rmse": {"Fz_N": float(rmse[2]), "Mx_Nm": float(rmse[3]), "My_Nm": float(rmse[4])},
        "heldout": held,
        "budget_note": f"{fit.evaluations} evaluations of at most {evals} (stopped: {stop}) in "
                       f"{identification_s / 60:.1f} min on {workers} processes including setup and compilation "
                       f"(thesis: > 2.5 h for 10,000); one simulation {1000 * one_s:.0f} ms vs "
                       f"{ref_s:.1f} s for the reference",
        "total_seconds": time.perf_counter() - t_all,
    }
    write_results("benchmarks_contact", out)
    print(f"identification {identification_s:.1f} s ({fit.evaluations} evaluations; setup {setup_s:.1f} s, "
          f"compile {compile_s:.1f} s, CMA-ES {fit_wall_s:.1f} s); one simulation {1000 * one_s:.1f} ms vs reference "
          f"{ref_s:.2f} s ({ref_s / one_s:.0f}×); NRMSE Fz {e[2]:.3f} Mx {e[3]:.3f} My {e[4]:.3f}; "
          f"position RMSE {pos_mm.round(2).tolist()} mm; CPU {identification_cpu_s:.0f} s (CMA-ES {fit_cpu_s:.0f} s); "
          f"load {load_start} → {load_fit}")


def pd_only(side: str = "right") -> None:
    tc = C.prepare_trial(run_ida(load_trial(trial_path()), methods=("cfp", "cfp1", "sta"), support_clamp=False))
    out = read_results("benchmarks_contact")
    st = FC.stance(tc, side)
    x0 = np.asarray(out["fda"]["start"]["x"])
    lay = FC.fda_layout(side)
    sph0 = st.spheres(lay.unpack(x0[None])[side][0], float(lay.z_offsets(x0[None])[side][0]))
    out["fda"]["pd"] = FC.open_loop_drift(st, sph0, controller="pd")
    write_results("benchmarks_contact", out)
    print("PD:", out["fda"]["pd"]["first_exceeds"], "completed", out["fda"]["pd"]["completed"])


if __name__ == "__main__":
    a = sys.argv[1:]
    if a == ["--pd"]:
        pd_only()
        sys.exit(0)
    main(int(a[0]) if a else 2, int(a[1]) if len(a) > 1 else 10000)
