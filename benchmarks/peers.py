"""gaitlib side by side with its peers, OpenSim 4.6 and biorbd 1.12.4, on the real trial
(``make peers``: each peer in its own venv from ``peers/*.txt``; OpenSim cannot share a
process with casadi, so each peer runs in a subprocess of its own venv).

Same frames, same model (exported by :mod:`gaitlib.apps.export`), same foot wrenches (CFP):

* agreement of the joint moments: the peers' generalised forces converted back to net
  joint moments (:func:`gaitlib.apps.export.moments_from_generalised_forces`) against
  :func:`gaitlib.kinetics.inverse_dynamics.joint_torques` (target ≤ 1e-6 N·m on identical inputs: OpenSim's
  ``InverseDynamicsSolver``, biorbd's ``InverseDynamics``); OpenSim's ID tool, which takes
  its own spline derivatives of the coordinates, is reported apart;
* OpenSim with BallJoints (``write_osim(..., spherical="ball")``, root unchanged), same
  ``coordinates.mot`` and external loads: its ID tool (``opensim_id_tool_balljoint_interior``
  and ``opensim_balljoint``: per joint, root force and moment, median) sets u = θ̇, the
  spline derivative of each coordinate, but a Ball mobiliser's u is the angular velocity in
  the parent frame and its generalised forces the moment in that frame (converted with
  ``spherical="ball"``). Checks: the solver on the BallJoint model with the right u
  (:func:`gaitlib.apps.export.ball_speeds_from_motion`) must agree with us to round-off
  (``opensim_balljoint_solver``); fed u = θ̇ as the tool does, it reproduces the tool's error
  (``opensim_balljoint_solver_qdot_as_u``; ``id_tool_vs_solver_qdot_as_u_interior_max_Nm``
  is what is left, the splines); every body's pose with the same coordinates in both models
  (``pose_vs_customjoint_max``);
* speed of IDA + joint moments, one run: gaitlib (``inverse_dynamics`` + ``joint_torques`` on
  its RNEA, as ``run_ida`` does it; ``gaitlib_closed_form``: ``joint_torques`` recomputing
  the RNEA), biorbd, OpenSim's solver, each against a bare ``pinocchio.rnea`` loop;
* whole chain: gaitlib C3D → joint moments (``load_trial`` + ``run_ida``, CFP; the least of
  three runs before and three after the peers) against OpenSim's IK tool on the exported
  ``.trc`` + its ID tool (each the least of three runs).

Run: ``make peers`` (or ``.venv/bin/python benchmarks/peers.py`` once the peer venvs exist).
Records ``results/peers.json``. On your own trial: ``make peers PEERS_ARGS="--trial my.c3d
--out my_peers.json"`` (any protocol; the trial needs plates under the feet for the CFP
wrenches). Wall times on a shared machine are inflated by the others'
load; the ratios are from one run.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

from ida_speed import best_of  # benchmarks/ is this script's folder

from gaitlib.apps import export as X
from gaitlib.io.data import trial_path
from gaitlib.kinetics.inverse_dynamics import FOOT_JOINT, inverse_dynamics, joint_torques
from gaitlib.io.trial import load_trial
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.book.results import write_results

ROOT = Path(__file__).resolve().parents[1]
PEERS = {"biorbd": ROOT / ".peers" / "biorbd" / "bin" / "python", "opensim": ROOT / ".peers" / "opensim" / "bin" / "python"}


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trial", type=Path, help="C3D file (default: the project's trial; then results/peers.json)")
    ap.add_argument("--keep", type=Path, help="folder to keep the exported and exchanged files in")
    ap.add_argument("--out", type=Path, help="JSON file for the numbers (default: results/peers.json for the "
                                             "project's trial, none for another one)")
    args = ap.parse_args(argv)
    for name, py in PEERS.items():
        if not py.exists():
            sys.exit(f"benchmarks/peers.py: no {name} venv at {py.parent.parent}; run `make peers`")
    path = trial_path() if args.trial is None else args.trial
    trial = load_trial(path)
    res = run_ida(trial, methods=("cfp",))
    model, motion, feet = res.model, res.motion, res.sharing["cfp"].feet
    n = len(motion.t_s)
    ours = joint_torques(model, motion, feet)
    valid = np.isfinite(ours).all(axis=1)
    d = model.createData()
    bare = best_of(lambda: [pin.rnea(model, d, motion.q[k], motion.v[k], motion.a[k]) for k in range(n)], 5)
    def ida_step():  # as run_ida does it: the moments reuse the inverse dynamics' own RNEA
        ida = inverse_dynamics(model, motion)
        return joint_torques(model, motion, feet, motion_torques=ida.tau_tilde)

    step = best_of(ida_step, 5)
    # joint_torques with its defaults alone (closed form, recomputing that RNEA)
    step_cf = best_of(lambda: (inverse_dynamics(model, motion), joint_torques(model, motion, feet)), 5)
    chain = best_of(lambda: run_ida(load_trial(path), methods=("cfp",)), 3)
    keep = args.keep  # optional: a folder to keep the exchanged files in
    with tempfile.TemporaryDirectory(prefix="gaitlib_peers_") as tmp:
        work = Path(keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        X.export_trial(path, work, sharing="cfp")
        X.write_osim(model, work / "model_ball.osim", spherical="ball")
        C, Cd, Cdd = X.coordinates_from_motion(model, motion)
        U_ball, Ud_ball = X.ball_speeds_from_motion(model, motion)
        inputs = {"coords": C, "speeds": Cd, "accelerations": Cdd, "t_s": motion.t_s,
                  "ball_speeds": U_ball, "ball_accelerations": Ud_ball,
                  "coordinate_names": np.array(X.coordinate_names(model))}
        for side, w in feet.items():
            at0 = w.at(np.zeros(3))
            inputs[f"{side}_force_N"] = np.nan_to_num(at0.force_N)
            inputs[f"{side}_moment_Nm"] = np.nan_to_num(at0.moment_Nm)
            inputs[f"{side}_segment"] = np.array(X.body_name(model, model.getJointId(FOOT_JOINT[side])))
        np.savez(work / "inputs.npz", **inputs)
        for name, py in PEERS.items():
            subprocess.run([str(py), str(ROOT / "benchmarks" / f"peer_{name}.py"), str(work)], check=True)
        bio = dict(np.load(work / "biorbd.npz"))
        osm = dict(np.load(work / "opensim.npz"))
    # the chain once more after the peers ran: the least of both sets, so that a change of the
    # machine's load during the run does not favour either side
    chain = min(chain, best_of(lambda: run_ida(load_trial(path), methods=("cfp",)), 3))

    def agreement(Q: np.ndarray, cols: slice = slice(None), *, spherical: str = "custom",
                  rows: np.ndarray = valid) -> float:
        theirs = X.moments_from_generalised_forces(model, C, Q, spherical=spherical)
        return float(np.nanmax(np.abs(theirs[rows, cols] - ours[rows, cols])))

    def interior(Q: np.ndarray) -> np.ndarray:  # the ID tool's spline ends left out
        return valid & np.isfinite(Q).all(axis=1) & (np.arange(n) > 10) & (np.arange(n) < n - 10)

    inner, ball_inner = interior(osm["Q_tool"]), interior(osm["Q_ball_tool"])
    joints = slice(6, None)  # the spherical joints (the root is the same CustomJoint in both models)
    ball_tool = X.moments_from_generalised_forces(model, C, np.nan_to_num(osm["Q_ball_tool"]), spherical="ball")
    ball_error = np.abs(ball_tool - ours)[ball_inner]
    numbers = {
        "n_frames": n,
        "n_frames_compared": int(valid.sum()),
        "agreement_max_Nm": {"biorbd": agreement(bio["Q"]), "opensim": agreement(osm["Q_solver"]),
                             "opensim_root_only": agreement(osm["Q_solver"], slice(0, 6)),
                             "opensim_id_tool_interior": agreement(osm["Q_tool"], rows=inner),
                             "opensim_balljoint_solver": agreement(osm["Q_ball_solver"], spherical="ball"),
                             "opensim_balljoint_solver_qdot_as_u": agreement(osm["Q_ball_solver_qdot"],
                                                                             spherical="ball"),
                             "opensim_id_tool_balljoint_interior": agreement(osm["Q_ball_tool"], spherical="ball",
                                                                             rows=ball_inner)},
        "opensim_balljoint": {  # ID tool on the BallJoint model, interior frames, against ours
            "id_tool_interior_joints_max_Nm": float(ball_error[:, joints].max()),
            "id_tool_interior_joints_median_Nm": float(np.median(ball_error[:, joints])),
            "id_tool_interior_root_force_max_N": float(ball_error[:, :3].max()),
            "id_tool_interior_root_moment_max_Nm": float(ball_error[:, 3:6].max()),
            "id_tool_interior_max_by_joint_Nm": {
                model.names[j]: float(ball_error[:, model.joints[j].idx_v:model.joints[j].idx_v + 3].max())
                for j in range(2, model.njoints)},
            "id_tool_vs_solver_qdot_as_u_interior_max_Nm": float(np.max(np.abs(
                ball_tool - X.moments_from_generalised_forces(model, C, osm["Q_ball_solver_qdot"],
                                                              spherical="ball"))[ball_inner])),
            "pose_vs_customjoint_max": float(osm["ball_pose_error_max"]),  # rotation entries (1) and origins (m)
            "id_tool_seconds": float(osm["ball_id_tool_seconds"])},
        "ida_seconds": {"gaitlib": step, "gaitlib_closed_form": step_cf, "biorbd": float(bio["seconds"]),
                        "opensim": float(osm["solver_seconds"]), "bare_rnea": bare},
        "ida_ratio_vs_bare_rnea": {"gaitlib": step / bare, "gaitlib_closed_form": step_cf / bare,
                                   "biorbd": float(bio["seconds"]) / bare,
                                   "opensim": float(osm["solver_seconds"]) / bare},
        "chain_seconds": {"gaitlib": chain, "opensim_ik_id": float(osm["ik_seconds"] + osm["id_tool_seconds"]),
                          "opensim_ik": float(osm["ik_seconds"]), "opensim_id_tool": float(osm["id_tool_seconds"])},
    }
    numbers["speedup"] = {"ida_vs_biorbd": numbers["ida_seconds"]["biorbd"] / step,
                          "ida_closed_form_vs_biorbd": numbers["ida_seconds"]["biorbd"] / step_cf,
                          "ida_vs_opensim": numbers["ida_seconds"]["opensim"] / step,
                          "chain_vs_opensim_ik_id": numbers["chain_seconds"]["opensim_ik_id"] / chain}
    for k, v in numbers.items():
        print(f"{k}: {v}")
    agree = numbers["agreement_max_Nm"]
    print(f"{path}: {n} frames ({numbers['n_frames_compared']} with CFP feet); joint moments vs biorbd "
          f"{agree['biorbd']:.1e} N·m, vs OpenSim's solver {agree['opensim']:.1e} N·m (target ≤ 1e-6); "
          f"IDA + moments {numbers['speedup']['ida_vs_biorbd']:.1f}× faster than biorbd; whole chain "
          f"{chain:.2f} s, {numbers['speedup']['chain_vs_opensim_ik_id']:.1f}× faster than OpenSim IK + ID")
    if args.out is not None:
        import json

        Path(args.out).write_text(json.dumps(numbers, indent=2, sort_keys=True) + "\n")
    elif args.trial is None:
        write_results("peers", numbers)


if __name__ == "__main__":
    main()
