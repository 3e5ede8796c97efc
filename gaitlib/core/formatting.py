"""Numbers for people and for JSON: values rounded to significant digits (NaN → null) and
plain-text tables."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "rounded",
    "format_table",
]


def rounded(obj: Any, *, digits: int = 10) -> Any:
    """Recursively convert numpy scalars/arrays to JSON types, floats rounded to ``digits``
    significant digits (so that tiny numbers such as an agreement of 1e-13 survive; NaN
    becomes ``None``)."""
    if isinstance(obj, dict):
        return {str(k): rounded(v, digits=digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [rounded(v, digits=digits) for v in list(obj)]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return None if math.isnan(x) else float(f"{x:.{digits}g}")
    return obj


def format_table(rows: list[dict], columns: list[str] | None = None, *, digits: int = 2,
                 headers: dict[str, str] | None = None) -> str:
    """Rows of dicts as a fixed-width text table (numbers rounded), for printing in chapters
    so that nbval compares them exactly."""
    if not rows:
        return "(no rows)"
    columns = columns or list(rows[0])
    headers = headers or {}

    def cell(v: Any) -> str:
        if isinstance(v, (float, np.floating)):
            return "nan" if math.isnan(v) else f"{v:.{digits}f}"
        return str(v)

    body = [[cell(r.get(c, "")) for c in columns] for r in rows]
    head = [headers.get(c, c) for c in columns]
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(v.rjust(w) for v, w in zip(b, widths)) for b in body]
    return "\n".join(lines)
