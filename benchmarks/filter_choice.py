"""Which marker filter gives the lowest joint-moment error? The chain on realistic synthetic trials.

Each trial is :func:`gaitlib.studies.synthetic.make_realistic_trial` (:data:`~gaitlib.studies.synthetic.REALISTIC`:
1.3 s overground-like walk, one contact per foot on its own plate and the feet on the floor at
the trial's ends, 1 mm marker noise, angle harmonics up to 12 Hz, plate noise 2 N / 0.5 N·m and
a 5 N vertical offset), one per seed and protocol, whose true joint moments are known. On each,
:func:`gaitlib.kinetics.pipeline.run_ida` runs once per marker filter (``ssa``,
``butterworth:6``, ``butterworth:10``, ``auto``, ``none``) with the sharing methods asked for,
and the joint moments are scored against the truth:

* ``hip`` / ``knee`` / ``ankle``: RMSE of the sagittal component (distal-segment y) of both
  sides; ``all``: RMSE over every component of every non-root joint. N·m and N·m/kg (the
  synthetic subject's mass).
* over the frames ``all_frames`` (all but the 50 ms at each end, where the splines end) and
  ``plates_cover`` (those of them in which no loaded foot stands off the plates: what the
  plates can tell), NaN frames (a method that shares nothing there) left out and counted
  (``coverage``: share of the scored frames with a finite moment).

Per protocol, filter and method: the median, min and max over the seeds; the cut-offs the
``auto`` filter chose (median over the marker coordinates, per seed); and which filter has the
lowest median. Printed as a table and written to ``results/benchmarks_filters.json``.

Run: ``.venv/bin/python benchmarks/filter_choice.py [--seeds 5] [--methods cfp,sta]
[--protocols hbm2,pig_full] [--plate-filter-hz HZ]`` (about a minute on 2 cores).

``--methods``: any sharing methods ``run_ida`` accepts (a plate-driven ``plates`` method is
being added; then pass ``--methods plates,sta``). ``--plate-filter-hz``: low-pass the plate
data at HZ — passed to ``run_ida`` as ``plate_filter_hz`` only if its signature has that
parameter (:func:`chain_options`); otherwise the run stops with a message, so that no table
claims a plate filter that was not applied.
"""

from __future__ import annotations

import argparse
import inspect
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from gaitlib.book.results import RESULTS_DIR, write_results
from gaitlib.core.formatting import format_table
from gaitlib.io.data import fullbody_trial_path, trial_path
from gaitlib.io.trial import load_trial
from gaitlib.kinetics.pipeline import run_ida
from gaitlib.protocols.protocol import load_protocol
from gaitlib.studies.synthetic import REALISTIC, SyntheticTrial, make_realistic_trial

FILTERS = ("ssa", "butterworth:6", "butterworth:10", "auto", "none")
METHODS = ("cfp", "sta")
PROTOCOLS = ("hbm2", "pig_full")
GROUPS = ("hip", "knee", "ankle", "all")
TRIM = 5  # frames left out at each end (the splines' ends), as gaitlib.studies.synthetic.recovery_errors
ORIGIN_DEPTH_M = 0.04  # AMTI-like sensor origin below the surface, as tests/test_synthetic.py


def subject_template(protocol: str) -> tuple[dict[str, np.ndarray], float, float, dict[str, float]]:
    """Marker cloud (frame 100), mass, height and PROCESSING values of the synthetic subject:
    the treadmill trial's for ``hbm2``, the full-body Plug-in-Gait walk's for the others (as
    ``tests/test_synthetic.py``)."""
    if protocol == "hbm2":
        trial, mass, height, proc = load_trial(trial_path()), 55.3, 1.72, {}
    else:
        trial, mass, height = load_trial(fullbody_trial_path()), 85.8, 1.735
        proc = {k: v for k, v in trial.subject.processing.items() if k not in ("Bodymass", "Height")}
    resolved = load_protocol(protocol).resolve(trial.labels)
    return {lab: trial.marker(lab)[100] for lab in resolved.label_of.values()}, mass, height, proc


def chain_options(plate_filter_hz: float | None) -> dict:
    """Keyword options for :func:`run_ida` beyond filter and methods: ``plate_filter_hz`` when
    asked for, if ``run_ida`` accepts it.

    Raises
    ------
    SystemExit
        ``plate_filter_hz`` asked for but ``run_ida`` has no such parameter (yet).
    """
    if plate_filter_hz is None:
        return {}
    if "plate_filter_hz" not in inspect.signature(run_ida).parameters:
        raise SystemExit(f"--plate-filter-hz {plate_filter_hz:g}: run_ida has no parameter plate_filter_hz yet; "
                         "nothing measured")
    return {"plate_filter_hz": float(plate_filter_hz)}


def scored_frames(syn: SyntheticTrial) -> dict[str, np.ndarray]:
    """Masks (n,) of the frames scored: ``all_frames`` (without ``TRIM`` at each end) and
    ``plates_cover`` (of those, the frames in which every foot carrying a load stands on its
    plate, i.e. inside its plate window; all of them for the lanes layout)."""
    n = len(syn.motion.t_s)
    inner = np.zeros(n, bool)
    inner[TRIM:n - TRIM] = True
    covered = inner.copy()
    if syn.plate_windows_s is not None:
        t = syn.motion.t_s
        for side, (a, b) in syn.plate_windows_s.items():
            loaded = np.abs(syn.feet[side].force_N[:, 2]) > 1e-9
            covered &= ~loaded | ((t >= a) & (t <= b))
    return {"all_frames": inner, "plates_cover": covered}


def moment_errors(syn: SyntheticTrial, tau: np.ndarray, mask: np.ndarray) -> dict[str, dict[str, float]]:
    """RMSE of the chain's torques ``tau`` (n, nv) against the truth over the frames ``mask``:
    per group (sagittal hip, knee, ankle of both sides; every component of every joint) in
    N·m and N·m/kg, with the share of those frames where the chain gave a finite moment."""
    model = syn.model
    out = {}
    for group in GROUPS:
        cols = []
        for j in range(2, model.njoints):
            name, iv = model.names[j], model.joints[j].idx_v
            if group == "all":
                cols += [iv, iv + 1, iv + 2]
            elif name.split("_")[0] == group:
                cols.append(iv + 1)  # sagittal: about the distal segment's y (left) axis
        err = (tau[np.ix_(mask, cols)] - syn.torques_Nm[np.ix_(mask, cols)])
        finite = np.isfinite(err)
        rmse = float(np.sqrt(np.mean(err[finite] ** 2))) if finite.any() else float("nan")
        out[group] = {"rmse_Nm": rmse, "rmse_Nm_per_kg": rmse / syn.mass_kg,
                      "coverage": float(finite.all(axis=1).mean()) if len(err) else float("nan")}
    return out


def _stats(values: list[float]) -> dict[str, float]:
    v = np.asarray(values, float)
    ok = v[np.isfinite(v)]
    if not len(ok):
        return {"median": float("nan"), "min": float("nan"), "max": float("nan"), "n": 0}
    return {"median": float(np.median(ok)), "min": float(ok.min()), "max": float(ok.max()), "n": int(len(ok))}


def study(*, seeds: int = 5, methods: tuple[str, ...] = METHODS, protocols: tuple[str, ...] = PROTOCOLS,
          filters: tuple[str, ...] = FILTERS, plate_filter_hz: float | None = None,
          workdir: Path | None = None) -> dict:
    """Run the whole comparison (module docstring) and return the results dictionary."""
    options = chain_options(plate_filter_hz)
    tmp = tempfile.TemporaryDirectory() if workdir is None else None
    workdir = Path(tmp.name if tmp else workdir)
    result = {"config": {"seeds": list(range(seeds)), "methods": list(methods), "protocols": list(protocols),
                         "filters": list(filters), "plate_filter_hz": plate_filter_hz,
                         "realistic_trial": {k: (repr(v) if not isinstance(v, (int, float, str)) else v)
                                             for k, v in REALISTIC.items()},
                         "origin_depth_m": ORIGIN_DEPTH_M, "trim_frames": TRIM},
              "protocols": {}}
    for protocol in protocols:
        tmpl, mass, height, proc = subject_template(protocol)
        per_seed: dict = {f: {m: [] for m in methods} for f in filters}
        cutoffs: list[float] = []
        seconds: dict[str, list[float]] = {f: [] for f in filters}
        failures: list[str] = []
        warned: set[str] = set()
        for seed in range(seeds):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                syn = make_realistic_trial(workdir / f"{protocol}_{seed}.c3d", protocol, tmpl, mass_kg=mass,
                                           height_m=height, processing=proc, seed=seed, origin_depth_m=ORIGIN_DEPTH_M)
                trial = load_trial(syn.path)
            warned |= {str(w.message).split(": ", 1)[-1].split(" (at ")[0] for w in caught}
            masks = scored_frames(syn)
            for filt in filters:
                t0 = time.perf_counter()
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        res = run_ida(trial, filter=filt, methods=tuple(methods), **options)
                except Exception as exc:  # a failure is a result here: record it, go on
                    failures.append(f"seed {seed} {filt}: {type(exc).__name__}: {exc}")
                    for m in methods:
                        per_seed[filt][m].append(None)
                    continue
                seconds[filt].append(time.perf_counter() - t0)
                if filt == "auto":
                    c = np.concatenate([np.ravel(v) for v in res.targets.filter_cutoffs_hz.values()])
                    cutoffs.append(float(np.nanmedian(c)))
                for m in methods:
                    per_seed[filt][m].append({k: moment_errors(syn, res.torques[m], mk) for k, mk in masks.items()})
        summary: dict = {}
        for filt in filters:
            summary[filt] = {}
            for m in methods:
                runs = per_seed[filt][m]
                summary[filt][m] = {
                    scope: {g: {"rmse_Nm": _stats([r[scope][g]["rmse_Nm"] if r else np.nan for r in runs]),
                                "rmse_Nm_per_kg": _stats([r[scope][g]["rmse_Nm_per_kg"] if r else np.nan for r in runs]),
                                "coverage": _stats([r[scope][g]["coverage"] if r else np.nan for r in runs])}
                            for g in GROUPS}
                    for scope in ("all_frames", "plates_cover")}
                summary[filt][m]["per_seed_all_joints_rmse_Nm"] = [
                    r["all_frames"]["all"]["rmse_Nm"] if r else None for r in runs]
        best = {}
        for m in methods:
            for scope in ("all_frames", "plates_cover"):
                for g in GROUPS:
                    med = {f: summary[f][m][scope][g]["rmse_Nm"]["median"] for f in filters}
                    ok = {f: v for f, v in med.items() if np.isfinite(v)}
                    best[f"{m}/{scope}/{g}"] = min(ok, key=ok.get) if ok else None
        result["protocols"][protocol] = {
            "mass_kg": mass, "errors": summary, "best_filter": best,
            "auto_cutoff_median_hz_per_seed": cutoffs, "auto_cutoff_median_hz": _stats(cutoffs),
            "run_ida_seconds_median": {f: float(np.median(v)) if v else None for f, v in seconds.items()},
            "failures": failures, "trial_warnings": sorted(warned)}
    if tmp is not None:
        tmp.cleanup()
    return result


def table(result: dict, *, scope: str = "all_frames") -> str:
    """Median [min–max] over the seeds of the RMSE (N·m), one row per protocol × method × filter."""
    rows = []
    for protocol, pr in result["protocols"].items():
        for m in result["config"]["methods"]:
            for f in result["config"]["filters"]:
                e = pr["errors"][f][m][scope]
                row = {"protocol": protocol, "method": m, "filter": f}
                for g in GROUPS:
                    s = e[g]["rmse_Nm"]
                    row[g] = (f"{s['median']:.3g} [{s['min']:.3g}–{s['max']:.3g}]" if s["n"] else "failed")
                row["all N·m/kg"] = f"{e['all']['rmse_Nm_per_kg']['median']:.3g}" if e["all"]["rmse_Nm"]["n"] else "-"
                row["coverage"] = f"{e['all']['coverage']['median']:.2f}" if e["all"]["coverage"]["n"] else "-"
                rows.append(row)
    heads = {g: f"{g} N·m" + (" (sagittal)" if g != "all" else " (all joints)") for g in GROUPS}
    return format_table(rows, headers=heads)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seeds", type=int, default=5, help="number of seeded trials per protocol (0 … N−1)")
    parser.add_argument("--methods", default=",".join(METHODS),
                        help="comma-separated sharing methods passed to run_ida (default cfp,sta)")
    parser.add_argument("--protocols", default=",".join(PROTOCOLS), help="comma-separated marker protocols")
    parser.add_argument("--filters", default=",".join(FILTERS), help="comma-separated marker filters")
    parser.add_argument("--plate-filter-hz", type=float, default=None,
                        help="low-pass the plate data at HZ (only if run_ida has plate_filter_hz)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "benchmarks_filters.json",
                        help="results file (default results/benchmarks_filters.json)")
    args = parser.parse_args(argv)
    split = lambda s: tuple(x.strip() for x in s.split(",") if x.strip())  # noqa: E731
    t0 = time.perf_counter()
    result = study(seeds=args.seeds, methods=split(args.methods), protocols=split(args.protocols),
                   filters=split(args.filters), plate_filter_hz=args.plate_filter_hz)
    result["seconds"] = time.perf_counter() - t0
    for scope in ("all_frames", "plates_cover"):
        print(f"\njoint-moment RMSE against the truth, median [min–max] over {args.seeds} seeds, frames: {scope}")
        print(table(result, scope=scope))
    for protocol, pr in result["protocols"].items():
        print(f"\n{protocol}: auto cut-offs (median over marker coordinates) per seed: "
              + ", ".join(f"{c:.1f}" for c in pr["auto_cutoff_median_hz_per_seed"]) + " Hz")
        for m in result["config"]["methods"]:
            print(f"  {m}: lowest median RMSE — all joints: {pr['best_filter'][f'{m}/all_frames/all']}, "
                  + ", ".join(f"{g}: {pr['best_filter'][f'{m}/all_frames/{g}']}" for g in GROUPS[:3])
                  + f" (plates_cover, all joints: {pr['best_filter'][f'{m}/plates_cover/all']})")
        for msg in pr["failures"]:
            print(f"  failed: {msg}")
        for msg in pr["trial_warnings"]:
            print(f"  trial warning: {msg}")
    path = write_results(args.out.name.removesuffix(".json"), result, directory=args.out.parent)
    print(f"\nwrote {path} ({result['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
