"""gaitlib side by side with its peers, OpenSim 4.6 and biorbd 1.12.4, on the real trial
(``make peers``: each peer in its own venv from ``peers/*.txt``; OpenSim cannot share a
process with casadi, so each peer runs in a subprocess of its own venv).

Same frames, same model (exported by :mod:`gaitlib.export`), same foot wrenches (CFP):

* agreement of the joint moments: the peers' generalised forces converted back to net
  joint moments (:func:`gaitlib.export.moments_from_generalised_forces`) against
  :func:`gaitlib.dynamics.joint_torques` (target ≤ 1e-6 N·m on identical inputs: OpenSim's
  ``InverseDynamicsSolver``, biorbd's ``InverseDynamics``); OpenSim's ID tool, which takes
  its own spline derivatives of the coordinates, is reported apart;
* speed of IDA + joint moments, one run: gaitlib (``inverse_dynamics`` + ``joint_torques`` on
  its RNEA, as ``run_ida`` does it; ``gaitlib_closed_form``: ``joint_torques`` recomputing
  the RNEA), biorbd, OpenSim's solver, each against a bare ``pinocchio.rnea`` loop;
* whole chain: gaitlib C3D → joint moments (``load_trial`` + ``run_ida``, CFP) against
  OpenSim's IK tool on the exported ``.trc`` + its ID tool.

Run: ``make peers`` (or ``.venv/bin/python benchmarks/peers.py`` once the peer venvs exist).
Records ``results/peers.json``. Wall times on a shared machine are inflated by the others'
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

from gaitlib import export as X
from gaitlib.data import trial_path
from gaitlib.dynamics import FOOT_JOINT, inverse_dynamics, joint_torques
from gaitlib.io import load_trial
from gaitlib.pipeline import run_ida
from gaitlib.results import write_results

ROOT = Path(__file__).resolve().parents[1]
PEERS = {"biorbd": ROOT / ".peers" / "biorbd" / "bin" / "python", "opensim": ROOT / ".peers" / "opensim" / "bin" / "python"}


def main() -> None:
    for name, py in PEERS.items():
        if not py.exists():
            sys.exit(f"benchmarks/peers.py: no {name} venv at {py.parent.parent}; run `make peers`")
    path = trial_path()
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
    keep = sys.argv[1] if len(sys.argv) > 1 else None  # optional: a folder to keep the exchanged files in
    with tempfile.TemporaryDirectory(prefix="gaitlib_peers_") as tmp:
        work = Path(keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        X.export_trial(path, work, sharing="cfp")
        C, Cd, Cdd = X.coordinates_from_motion(model, motion)
        inputs = {"coords": C, "speeds": Cd, "accelerations": Cdd, "t_s": motion.t_s,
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

    def agreement(Q: np.ndarray, cols: slice = slice(None)) -> float:
        theirs = X.moments_from_generalised_forces(model, C, Q)
        return float(np.nanmax(np.abs(theirs[valid, cols] - ours[valid, cols])))

    tool_rows = valid & np.isfinite(osm["Q_tool"]).all(axis=1)
    inner = tool_rows & (np.arange(n) > 10) & (np.arange(n) < n - 10)  # the ID tool's spline ends left out
    tool_theirs = X.moments_from_generalised_forces(model, C, np.nan_to_num(osm["Q_tool"]))
    numbers = {
        "n_frames": n,
        "n_frames_compared": int(valid.sum()),
        "agreement_max_Nm": {"biorbd": agreement(bio["Q"]), "opensim": agreement(osm["Q_solver"]),
                             "opensim_root_only": agreement(osm["Q_solver"], slice(0, 6)),
                             "opensim_id_tool_interior": float(np.max(np.abs(tool_theirs[inner] - ours[inner])))},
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
    write_results("peers", numbers)


if __name__ == "__main__":
    main()
