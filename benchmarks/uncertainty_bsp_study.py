"""Whole BSP study of thesis Section 5.4.1: 5 families x 3 levels x 1000 samples (15,000 IDAs
over all single-support instants of the trial).

Mass, COM and inertia go through the joint-torque regressor; lengths by RNEA per sample,
spread over a ProcessPoolExecutor. Prints the wall time (target <= 60 s on 2 cores) and the
ratio against one brute-force RNEA IDA of all instants measured in the same process.
Run: .venv/bin/python benchmarks/uncertainty_bsp_study.py [n_workers]
Records the wall time in results/benchmarks_uncertainty.json, which the chapter reports.
"""

import sys
import time
from concurrent.futures import ProcessPoolExecutor

from gaitlib.studies import uncertainty as U
from gaitlib.io.data import trial_path
from gaitlib.io.trial import load_trial
from gaitlib.book.results import write_results


def main(workers: int = 2, n_samples: int = 1000) -> None:
    study = U.prepare_study(load_trial(trial_path()))
    t0 = time.perf_counter()
    U.brute_force_torques(study, study.body)
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as ex:
        U.bsp_study_all(study, n_samples=n_samples, executor=ex)
    wall = time.perf_counter() - t0
    n = len(U.FAMILIES) * len(U.LEVELS_PCT) * n_samples
    print(f"{n} perturbed IDAs x {study.n_instants} instants on {workers} workers: {wall:.1f} s "
          f"(= {wall / t_one:.0f} single RNEA IDAs; brute force would be {n} of them, "
          f"about {n * t_one / workers:.0f} s on {workers} cores)")
    write_results("benchmarks_uncertainty", {"bsp_study_seconds": wall, "workers": workers, "n_samples": n_samples,
                                             "single_ida_seconds": t_one})


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 2)
