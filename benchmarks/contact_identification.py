"""Contact-model identification studies of thesis Chapter 6 on the real trial, and their speed.

Runs every CMA-ES study of the chapter (sphere count, single-component h vectors, single foot
against its plate, the normal-only fit with held-out strides, sharing on every clean double
support, the synthetic identifiability check), each with the thesis's budget of about 12,000
objective evaluations, seeded, and the normal fit with three seeds at 1x and 4x that budget; then times one objective evaluation and the normal-only
identification in process and on a ProcessPoolExecutor. Everything goes to
results/benchmarks_contact.json, which the chapter (notebooks/06_contact) quotes and re-checks.

OpenBLAS is limited to one thread before numpy is imported: pycma decomposes the 40 x 40
covariance every generation, and on a shared 2-core machine a multi-threaded BLAS made that
step ten times slower than the whole objective.

Run: .venv/bin/python benchmarks/contact_identification.py [n_workers] [max_evaluations] [--only=NAME]
(--only=speed re-measures the timings, --only=<study> re-runs one study; the rest is kept.)
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402

from gaitlib.contact import spheres as C
from gaitlib.io.data import trial_path
from gaitlib.io.trial import load_trial
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.book.results import write_results


def _steps(tc, evals: int) -> list:
    return [("normal_fit", lambda: C.normal_fit_study(tc, max_evaluations=evals)),
            ("sphere_count", lambda: C.sphere_count_study(tc, max_evaluations=evals)),
            ("sharing", lambda: C.sharing_study(tc, max_evaluations=evals)),
            ("synthetic", lambda: C.synthetic_study(max_evaluations=evals)),
            ("single_foot", lambda: C.single_foot_study(tc, max_evaluations=evals)),
            ("h_vectors", lambda: C.h_vector_study(tc, max_evaluations=evals)),
            ("budget", lambda: C.budget_study(tc, budgets=(evals, 4 * evals)))]


def only(name: str, workers: int = 2, evals: int = 12000) -> None:
    """Re-run one entry (a study, or ``speed`` e.g. when the shared machine is quieter) and
    keep the other stored results."""
    from gaitlib.book.results import read_results

    tc = C.prepare_trial(run_ida(load_trial(trial_path()), methods=("cfp", "cfp1", "sta"), support_clamp=False))
    out = read_results("benchmarks_contact", **_directory())
    if name == "speed":
        with ProcessPoolExecutor(workers) as ex:
            out["speed"] = C.speed_study(tc, executor=ex, chunks=workers, max_evaluations=evals)
        _report(out, workers)
    else:
        step = dict(_steps(tc, evals))[name]
        t0 = time.perf_counter()
        out[name] = step()
        out[name + "_seconds"] = time.perf_counter() - t0
        print(f"{name}: {out[name + '_seconds']:.1f} s")
    write_results("benchmarks_contact", out, **_directory())


def _directory() -> dict:
    return {"directory": Path(os.environ["CONTACT_BENCH_DIR"])} if "CONTACT_BENCH_DIR" in os.environ else {}


def _report(out: dict, workers: int) -> None:
    sp = out["speed"]
    print(f"one objective evaluation over {sp['n_frames']} frames: {sp['objective_one_candidate_us']:.0f} us "
          f"({sp['objective_per_candidate_in_batch_us']:.0f} us per candidate in a batch of 16); "
          f"identification ({sp['identification_evaluations']} evaluations): {sp['identification_seconds']:.2f} s in process, "
          f"{sp['identification_seconds_executor']:.2f} s on {workers} processes (thesis: 14 s, 12,000)")


def main(workers: int = 2, evals: int = 12000) -> None:
    t_all = time.perf_counter()
    tc = C.prepare_trial(run_ida(load_trial(trial_path()), methods=("cfp", "cfp1", "sta"), support_clamp=False))
    out = {"max_evaluations": evals, "seed": 1, "workers": workers,
           "belt_speed_m_s": tc.belt_speed_m_s, "sphere_z_m": {s: k.sphere_z_m for s, k in tc.kin.items()}}
    for name, fn in _steps(tc, evals):
        t0 = time.perf_counter()
        out[name] = fn()
        out[name + "_seconds"] = time.perf_counter() - t0
        print(f"{name}: {out[name + '_seconds']:.1f} s", flush=True)
    with ProcessPoolExecutor(workers) as ex:
        out["speed"] = C.speed_study(tc, executor=ex, chunks=workers, max_evaluations=evals)
    _report(out, workers)
    out["total_seconds"] = time.perf_counter() - t_all
    # keys written by other benchmarks into the same file (benchmarks/contact_fda.py: "fda")
    # are kept; they must be re-run when the IDA-approach optimum they start from changes
    from gaitlib.book.results import read_results
    try:
        previous = read_results("benchmarks_contact", **_directory())
    except FileNotFoundError:
        previous = {}
    for key in ("fda",):
        if key in previous:
            out[key] = previous[key]
    write_results("benchmarks_contact", out, **_directory())
    print(f"total {out['total_seconds']:.0f} s")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    sel = [a.split("=", 1)[1] for a in sys.argv[1:] if a.startswith("--only=")]
    n_workers, n_evals = (int(args[0]) if args else 2), (int(args[1]) if len(args) > 1 else 12000)
    if sel:
        only(sel[0], n_workers, n_evals)
    else:
        main(n_workers, n_evals)
