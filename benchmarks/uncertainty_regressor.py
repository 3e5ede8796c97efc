"""Joint-torque regressor vs brute-force RNEA for the BSP Monte Carlo (thesis Section 5.4.1).

Prints the per-sample time of both routes over all single-support instants of the trial, their
ratio (speed-up), and the largest difference of the RMSEs for the same seeded samples.
Run: .venv/bin/python benchmarks/uncertainty_regressor.py
"""

import time

import numpy as np

from gaitlib.studies import uncertainty as U
from gaitlib.io.data import trial_path
from gaitlib.io.trial import load_trial


def main(n_brute: int = 30, n_regressor: int = 1000) -> None:
    study = U.prepare_study(load_trial(trial_path()))
    U.bsp_study(study, "mass", 10, n_samples=2)  # builds and caches the regressor
    t0 = time.perf_counter()
    brute = U.bsp_study(study, "mass", 10, n_samples=n_brute, method="brute")
    t_brute = (time.perf_counter() - t0) / n_brute
    t0 = time.perf_counter()
    reg = U.bsp_study(study, "mass", 10, n_samples=n_regressor, method="regressor")
    t_reg = (time.perf_counter() - t0) / n_regressor
    diff = np.abs(reg.rmse[:n_brute] - brute.rmse).max()
    print(f"{study.n_instants} instants, 9 DOF: brute force {1e3 * t_brute:.2f} ms/sample, "
          f"regressor {1e3 * t_reg:.3f} ms/sample -> speed-up x{t_brute / t_reg:.0f}; "
          f"max |RMSE difference| {diff:.1e} N·m")


if __name__ == "__main__":
    main()
