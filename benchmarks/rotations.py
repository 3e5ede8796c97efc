"""Batched rotations: gaitlib.core.rotations against scipy.spatial.transform.Rotation.

The consistency solve and the IDA convert rotations for every frame of a trial at once (the
real trial: 1206 frames × 8 bodies ≈ 10⁴ rotations per call). For each conversion both sides
get the same random rotations (seeded) and the same output layout; the median and the spread
(min–max) of 7 runs of 50 calls each are reported, single thread, and the largest difference
between the two results (a difference of one unit in the last place, repeated over the
consistency solve's iterations, moves the chain's joint moments in their 9th digit). Run: ``.venv/bin/python benchmarks/rotations.py`` (writes
``results/benchmarks_rotations.json``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from gaitlib.core import rotations as R

N = 1206 * 8
RUNS, CALLS = 7, 50


def timed(fn) -> dict[str, float]:
    out = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        for _ in range(CALLS):
            fn()
        out.append((time.perf_counter() - t0) / CALLS * 1e6)
    return {"median_us": float(np.median(out)), "min_us": float(np.min(out)), "max_us": float(np.max(out))}


def main() -> None:
    rng = np.random.default_rng(0)
    rot = Rotation.random(N, random_state=rng)
    mats, quats = rot.as_matrix(), rot.as_quat()  # scipy's quaternions are (x, y, z, w), as Pinocchio's
    small = Rotation.from_rotvec(rng.normal(scale=0.5, size=(N, 3)))  # below π, as log3_batch requires
    small_m, w = small.as_matrix(), small.as_rotvec()
    other = Rotation.random(N, random_state=rng)
    cases = {
        "matrix_to_quaternion": (lambda: R.rotation_to_quaternion(mats), lambda: Rotation.from_matrix(mats).as_quat(),
                                 lambda a, b: np.minimum(abs(a - b), abs(a + b))),
        "quaternion_to_matrix": (lambda: R.quaternion_matrices(quats), lambda: Rotation.from_quat(quats).as_matrix(),
                                 lambda a, b: abs(a - b)),
        "log3 (matrix_to_rotvec)": (lambda: R.log3_batch(small_m)[0], lambda: Rotation.from_matrix(small_m).as_rotvec(),
                                    lambda a, b: abs(a - b)),
        "exp3 (rotvec_to_quaternion)": (lambda: R.exp3_quaternion(w), lambda: Rotation.from_rotvec(w).as_quat(),
                                        lambda a, b: np.minimum(abs(a - b), abs(a + b))),
        "exp3 at small steps (1e-4 rad)": (lambda: R.exp3_quaternion(1e-4 * w), lambda: Rotation.from_rotvec(1e-4 * w).as_quat(),
                                           lambda a, b: np.minimum(abs(a - b), abs(a + b))),
        "quaternion_product": (lambda: R.quaternion_product(quats, other.as_quat()),
                               lambda: (Rotation.from_quat(quats) * other).as_quat(),
                               lambda a, b: np.minimum(abs(a - b), abs(a + b))),
    }
    rows = {}
    for name, (ours, scipy_fn, diff) in cases.items():
        a, b = ours(), scipy_fn()
        rows[name] = {"gaitlib": timed(ours), "scipy": timed(scipy_fn), "max_abs_difference": float(np.max(diff(a, b)))}
        rows[name]["scipy_over_gaitlib"] = rows[name]["scipy"]["median_us"] / rows[name]["gaitlib"]["median_us"]
        print(f"{name:30s} gaitlib {rows[name]['gaitlib']['median_us']:8.1f} µs  scipy {rows[name]['scipy']['median_us']:8.1f} µs"
              f"  ratio {rows[name]['scipy_over_gaitlib']:.2f}  max |Δ| {rows[name]['max_abs_difference']:.1e}")
    out = Path(__file__).resolve().parents[1] / "results" / "benchmarks_rotations.json"
    out.write_text(json.dumps({"n_rotations": N, "runs": RUNS, "calls_per_run": CALLS, "threads": 1, "cases": rows},
                              indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
