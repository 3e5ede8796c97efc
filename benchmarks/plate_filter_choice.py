"""Does low-passing the plates help the plate-driven joint moments? The chain on the realistic
synthetic trials of ``benchmarks/filter_choice.py`` (5 seeds × hbm2 and pig_full, SSA markers,
the default ``plates`` sharing) with the plates as recorded and low-passed at 6, 10 and 20 Hz
(``run_ida(plate_filter_hz=…)``; Kristianslund et al. 2012 recommend the markers' cut-off to
avoid impact artefacts). Writes the all-joint RMSE against the truth (median and spread over
the seeds) to ``results/benchmarks_plate_filter.json``.

Run: ``.venv/bin/python benchmarks/plate_filter_choice.py`` (about 1 min on one core).
"""

from __future__ import annotations

import importlib.util
import json
import sys
import time
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location("filter_choice", Path(__file__).resolve().parent / "filter_choice.py")
_FC = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(_FC)  # the sibling benchmark (its realistic synthetic trials and scoring)
study = _FC.study

CUTOFFS = (None, 6.0, 10.0, 20.0)


def main() -> int:
    t0 = time.perf_counter()
    out = {"config": {"seeds": 5, "filter": "ssa", "method": "plates", "cutoffs_hz": list(CUTOFFS)}, "rows": []}
    for hz in CUTOFFS:
        res = study(seeds=5, methods=("plates",), filters=("ssa",), plate_filter_hz=hz)
        for proto, d in res["protocols"].items():
            for scope in ("all_frames", "plates_cover"):
                e = d["errors"]["ssa"]["plates"][scope]["all"]["rmse_Nm"]
                out["rows"].append({"protocol": proto, "plate_filter_hz": hz, "frames": scope,
                                    "rmse_Nm_median": e["median"], "rmse_Nm_min": e["min"], "rmse_Nm_max": e["max"]})
    out["seconds"] = time.perf_counter() - t0
    for r in out["rows"]:
        print(f"{r['protocol']:9s} plates {str(r['plate_filter_hz']):>5} Hz  {r['frames']:12s} "
              f"all-joint RMSE {r['rmse_Nm_median']:.2f} [{r['rmse_Nm_min']:.2f}–{r['rmse_Nm_max']:.2f}] N·m")
    path = Path(__file__).resolve().parents[1] / "results" / "benchmarks_plate_filter.json"
    path.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {path} ({out['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
