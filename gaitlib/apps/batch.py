"""Many trials at once: ``gaitlib batch PATHS… --out DIR [--workers N] [--scheduler ADDRESS]``.

Each trial goes through the very command a user would type for it,
``gaitlib ida TRIAL --out DIR/<trial stem> [IDA options]`` (:func:`gaitlib.apps.ida_command.main`), as one
task of a ``concurrent.futures`` executor:

* by default a local process pool (``--workers N``, default the number of cores);
* with ``--scheduler ADDRESS``, the executor of a Dask ``distributed`` client connected to
  that scheduler (``tcp://host:8786`` of a lab's cluster, or the address of a
  ``distributed.LocalCluster``), so a cluster replaces the local pool with no code change;
* :func:`run_batch` accepts any other ``concurrent.futures.Executor``.

A bad file never stops the batch: each task returns a :class:`TrialOutcome` whatever happens
(the exit status of the command, its last error line, or the exception that escaped it),
and the batch ends with a summary table — written to ``DIR/batch_summary.csv`` and printed —
of every trial's status, error line and headline numbers (from its ``summary.json``). A tqdm
progress bar runs on stderr when stderr is a terminal.

Output capture is per thread, so tasks that share a process (threaded Dask workers) keep
their messages apart.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import csv
import io
import json
import os
import shlex
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

__all__ = ["HEADLINE_COLUMNS", "TrialOutcome", "add_parser", "format_summary", "run", "run_batch", "run_trial",
           "write_summary"]

#: Headline numbers of a trial's ``summary.json`` shown in the batch table: column → key path.
HEADLINE_COLUMNS: dict[str, tuple[str, ...]] = {
    "consistency_residual_mm": ("consistency_residual_rms_mm",),
    "root_residual_max": ("residual_root_wrench_max",),
    "single_support_Fz_rmse_N": ("total_wrench_rmse", "single_support", "Fz", "mean"),
    "trailing_Fz_rmse_N": ("sharing_rmse", "*", "trailing", "Fz"),
    "dynamic_residual_pct_bw": ("dynamic_residual", "force_rms_pct_bw"),
}


@dataclass(frozen=True)
class TrialOutcome:
    """What one trial of a batch gave.

    Attributes
    ----------
    trial : str
        The C3D path as given.
    out_dir : str
        Where ``gaitlib ida`` wrote its files.
    status : {"ok", "failed"}
    exit_code : int
        Of ``gaitlib ida`` (0 ok, 2 bad input); 1 when an exception escaped the command.
    error : str
        Last line of the command's error output ("" when ok).
    seconds : float
        Wall time of the task in its worker, s.
    headline : dict
        :data:`HEADLINE_COLUMNS` read from the trial's ``summary.json`` (empty on failure).
    """

    trial: str
    out_dir: str
    status: str
    exit_code: int
    error: str
    seconds: float
    headline: dict[str, float | None] = field(default_factory=dict)


# ----------------------------------------------------------------------- per-thread capture
class _ThreadLocalStream(io.TextIOBase):
    """A text stream that writes to the calling thread's buffer when it has one, else to
    the stream it replaced."""

    def __init__(self, fallback) -> None:
        self.fallback = fallback
        self.local = threading.local()

    def write(self, s: str) -> int:
        buf = getattr(self.local, "buffer", None)
        return (buf if buf is not None else self.fallback).write(s)

    def flush(self) -> None:
        buf = getattr(self.local, "buffer", None)
        (buf if buf is not None else self.fallback).flush()

    def isatty(self) -> bool:
        return getattr(self.local, "buffer", None) is None and self.fallback.isatty()


_capture_lock = threading.Lock()
_capture_users = 0


@contextlib.contextmanager
def _captured() -> Iterator[tuple[io.StringIO, io.StringIO]]:
    """Route this thread's ``sys.stdout`` / ``sys.stderr`` writes to two buffers; other
    threads are unaffected. The process's streams are restored when the last capture ends."""
    global _capture_users
    with _capture_lock:
        if _capture_users == 0:
            sys.stdout, sys.stderr = _ThreadLocalStream(sys.stdout), _ThreadLocalStream(sys.stderr)
        _capture_users += 1
        out, err = sys.stdout, sys.stderr
    bufs = io.StringIO(), io.StringIO()
    out.local.buffer, err.local.buffer = bufs
    try:
        yield bufs
    finally:
        out.local.buffer = err.local.buffer = None
        with _capture_lock:
            _capture_users -= 1
            if _capture_users == 0:
                sys.stdout, sys.stderr = out.fallback, err.fallback


# ------------------------------------------------------------------------------- one trial
def _headline(summary: dict) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for column, keys in HEADLINE_COLUMNS.items():
        value = summary
        for key in keys:
            if not isinstance(value, dict):
                value = None
                break
            value = value.get(summary.get("sharing", "cfp") if key == "*" else key)
        out[column] = float(value) if isinstance(value, (int, float)) else None
    return out


def run_trial(trial: str | os.PathLike, out_dir: str | os.PathLike, ida_args: Sequence[str] = ()) -> TrialOutcome:
    """Run ``gaitlib ida TRIAL --out OUT_DIR *ida_args`` in this process and report it.

    Never raises for a bad trial: a non-zero exit status or an exception becomes a
    ``"failed"`` :class:`TrialOutcome` with the error line.
    """
    from gaitlib.apps import ida_command

    t0 = time.perf_counter()
    code, error = 1, ""
    with _captured() as (_, err):
        try:
            code = ida_command.main(["ida", str(trial), "--out", str(out_dir), *ida_args])
        except SystemExit as exc:  # argparse rejecting an option
            code = exc.code if isinstance(exc.code, int) else 2
        except Exception as exc:  # noqa: BLE001 - one bad trial must not stop the batch
            error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")
    if code != 0 and not error:
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        error = lines[-1] if lines else f"gaitlib ida exited with status {code}"
    headline: dict[str, float | None] = {}
    summary = Path(out_dir) / "summary.json"
    if code == 0 and summary.is_file():
        headline = _headline(json.loads(summary.read_text(encoding="utf-8")))
    return TrialOutcome(trial=str(trial), out_dir=str(out_dir), status="ok" if code == 0 else "failed",
                        exit_code=int(code), error=error, seconds=time.perf_counter() - t0, headline=headline)


# ------------------------------------------------------------------------------- the batch
def _out_dirs(paths: Sequence[Path], out: Path) -> list[Path]:
    """``out/<stem>``, with ``_2``, ``_3``… for repeated stems (in the order given)."""
    seen: dict[str, int] = {}
    dirs = []
    for p in paths:
        stem = Path(p).stem
        seen[stem] = seen.get(stem, 0) + 1
        dirs.append(out / (stem if seen[stem] == 1 else f"{stem}_{seen[stem]}"))
    return dirs


def run_batch(
    paths: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    *,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    ida_args: Sequence[str] = (),
    progress: bool | None = None,
) -> list[TrialOutcome]:
    """Run :func:`run_trial` on every path through an executor; outcomes in input order.

    Parameters
    ----------
    paths : sequence of path
        C3D files; a missing or invalid one gives a ``"failed"`` outcome, not an exception.
    out : path
        Each trial writes into ``out/<stem>`` (repeated stems get ``_2``, ``_3``…).
    executor : concurrent.futures.Executor, optional
        Default: a local process pool of ``workers`` processes (``forkserver`` start, so a
        caller's threads are not forked), shut down at the end. A Dask client's
        ``get_executor()`` serves as well.
    workers : int, optional
        Size of the default pool (default ``os.cpu_count()``).
    ida_args : sequence of str
        Extra options of ``gaitlib ida`` for every trial (e.g. ``["--sharing", "sta"]``).
    progress : bool, optional
        tqdm bar on stderr; ``None`` shows it only on a terminal.

    Returns
    -------
    list of TrialOutcome
    """
    from tqdm import tqdm

    if workers is not None and workers < 1:
        raise ValueError(f"workers must be ≥ 1, got {workers}")
    paths = [Path(p) for p in paths]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dirs = _out_dirs(paths, out)
    own = executor is None
    if own:
        import multiprocessing as mp

        executor = cf.ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1,
                                          mp_context=mp.get_context("forkserver"))
    results: list[TrialOutcome | None] = [None] * len(paths)
    bar = tqdm(total=len(paths), desc="gaitlib batch", unit="trial", file=sys.stderr,
               disable=None if progress is None else not progress, leave=False)
    try:
        futures = {executor.submit(run_trial, str(p), str(d), tuple(ida_args)): i
                   for i, (p, d) in enumerate(zip(paths, dirs))}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            try:
                results[i] = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker or unpicklable result
                results[i] = TrialOutcome(str(paths[i]), str(dirs[i]), "failed", 1,
                                          f"worker failed: {type(exc).__name__}: {exc}", float("nan"))
            bar.update(1)
    finally:
        bar.close()
        if own:
            executor.shutdown()
    return [r for r in results if r is not None]


def _rows(outcomes: Sequence[TrialOutcome]) -> list[dict]:
    rows = []
    for o in outcomes:
        row = {k: v for k, v in asdict(o).items() if k != "headline"}
        row |= {c: o.headline.get(c) for c in HEADLINE_COLUMNS}
        rows.append(row)
    return rows


def write_summary(outcomes: Sequence[TrialOutcome], path: str | os.PathLike) -> Path:
    """The batch table as CSV (one row per trial, :class:`TrialOutcome` fields and the
    :data:`HEADLINE_COLUMNS`; empty cells where a number is missing)."""
    path = Path(path)
    rows = _rows(outcomes)
    columns = [*(k for k in TrialOutcome.__dataclass_fields__ if k != "headline"), *HEADLINE_COLUMNS]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path


def format_summary(outcomes: Sequence[TrialOutcome]) -> str:
    """The batch table as fixed-width text (trial, status, seconds, headline numbers, error)."""
    from gaitlib.core.formatting import format_table

    rows = [{"trial": Path(r["trial"]).name, "status": r["status"], "seconds": r["seconds"],
             **{c: ("-" if r[c] is None else r[c]) for c in HEADLINE_COLUMNS}, "error": r["error"]}
            for r in _rows(outcomes)]
    n_ok = sum(o.status == "ok" for o in outcomes)
    return format_table(rows) + f"\n{n_ok} of {len(outcomes)} trials ok"


# ---------------------------------------------------------------------------------- CLI
def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``gaitlib batch`` on the ``gaitlib`` subparsers."""
    p = sub.add_parser("batch", help="inverse dynamics of many trials in parallel (local pool or Dask)")
    p.add_argument("trials", nargs="+", type=Path, help="C3D files")
    p.add_argument("--out", type=Path, required=True, help="output directory (one folder per trial + batch_summary.csv)")
    p.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    p.add_argument("--scheduler", help="address of a Dask distributed scheduler (e.g. tcp://host:8786); "
                                       "replaces the local pool")
    p.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to wait for the scheduler")
    p.add_argument("--ida-args", default="", help="options passed to every 'gaitlib ida' run, quoted, "
                                                  "e.g. --ida-args '--sharing sta'")
    p.set_defaults(run=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run ``gaitlib batch``: exit 0 when every trial succeeded, 1 when some failed, 2 on a
    bad option."""
    ida_args = shlex.split(args.ida_args)
    if args.workers is not None and args.workers < 1:
        print(f"gaitlib batch: --workers must be ≥ 1, got {args.workers}", file=sys.stderr)
        return 2
    with contextlib.ExitStack() as stack:
        executor = None
        if args.scheduler:
            from distributed import Client

            try:
                client = stack.enter_context(Client(args.scheduler, timeout=args.connect_timeout, set_as_default=False))
            except OSError as exc:
                print(f"gaitlib batch: cannot reach the Dask scheduler at {args.scheduler}: {exc}", file=sys.stderr)
                return 2
            executor = client.get_executor(pure=False)
        outcomes = run_batch(args.trials, args.out, executor=executor, workers=args.workers, ida_args=ida_args)
    csv_path = write_summary(outcomes, Path(args.out) / "batch_summary.csv")
    print(format_summary(outcomes))
    print(f"wrote {csv_path}")
    return 0 if all(o.status == "ok" for o in outcomes) else 1
