"""The C3D file itself: reading it with ezc3d, its parameters, rates and size, and the unit
tables that convert its values to SI (the only place where mm, N·mm and degrees are known).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitlib.core.errors import C3DReadError, UnitError

__all__ = [
    "ANGLE_TO_RAD",
    "COP_THRESHOLD_N",
    "FORCE_TO_N",
    "LENGTH_TO_M",
    "MOMENT_TO_NM",
    "POWER_TO_W",
    "UNLABELLED_PATTERN",
    "param",
    "scalar",
    "numeric_entries",
    "unit_factor",
    "contiguous_runs",
    "read_c3d",
    "check_rates",
    "expected_size_bytes",
]


LENGTH_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


MOMENT_TO_NM = {"Nmm": 1e-3, "N.mm": 1e-3, "Nm": 1.0, "N.m": 1.0}


FORCE_TO_N = {"N": 1.0}


ANGLE_TO_RAD = {"deg": np.pi / 180.0, "rad": 1.0}


POWER_TO_W = {"W": 1.0}


#: Vertical force below which the centre of pressure is undefined (N).
COP_THRESHOLD_N = 20.0


#: Vicon's names for unlabelled trajectories (``*36``): never required, never gap-filled.
UNLABELLED_PATTERN = r"\*\d+"


def param(params: dict, group: str, name: str, default=None):
    try:
        return params[group][name]["value"]
    except KeyError:
        return default


def scalar(value) -> float | None:
    if value is None:
        return None
    arr = np.asarray(value, dtype=float).ravel()
    return float(arr[0]) if arr.size else None


def numeric_entries(group: dict) -> dict[str, float]:
    """The numeric scalar entries of a C3D parameter group (strings are skipped)."""
    out = {}
    for k, entry in group.items():
        if not isinstance(entry, dict):
            continue
        try:
            v = scalar(entry.get("value"))
        except (TypeError, ValueError):
            continue
        if v is not None and np.isfinite(v):
            out[k] = v
    return out


def unit_factor(table: dict[str, float], unit: str, what: str, path: Path) -> float:
    """Conversion factor to SI of a unit string, compared case-insensitively (``MM`` = ``mm``)."""
    folded = {k.lower(): v for k, v in table.items()}
    try:
        return folded[unit.strip().lower()]
    except KeyError:
        raise UnitError(f"{path}: unknown {what} unit '{unit}'; known: {sorted(table)}") from None


def contiguous_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index pairs of the True runs of a 1-D boolean mask."""
    idx = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b) - 1) for a, b in zip(idx[::2], idx[1::2])]


def read_c3d(path: Path):
    import ezc3d

    if not path.is_file():
        raise FileNotFoundError(f"C3D file not found: {path}")
    with path.open("rb") as fh:
        head = fh.read(1024)
    if len(head) < 512 or head[1] != 0x50:
        raise C3DReadError(f"{path}: not a C3D file (bad header key)")
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises plain RuntimeError/IOError on bad data
        raise C3DReadError(f"{path}: cannot be read as C3D ({exc})") from exc
    check_rates(head, c3d["parameters"], path)
    expected = expected_size_bytes(head, c3d["parameters"])
    actual = path.stat().st_size
    if actual < expected:
        raise C3DReadError(f"{path}: truncated: its header promises {expected} bytes, "
                           f"the file has {actual}")
    return c3d


def check_rates(head: bytes, params: dict, path: Path) -> None:
    """``POINT:RATE`` and ``ANALOG:RATE`` must agree with the raw header's frame rate (words
    11–12) and analog samples per frame (word 10): a rate edited in one place only is
    reported as such, not as marker gaps or a truncated file (ezc3d silently takes the
    parameters' values). DEC-float files are not checked."""
    import struct

    processor = head[512 + 3] if len(head) > 515 else 84
    if processor == 85:
        return
    endian = ">" if processor == 86 else "<"
    per_frame = struct.unpack(endian + "H", head[18:20])[0]
    head_rate = struct.unpack(endian + "f", head[20:24])[0]
    rate = scalar(param(params, "POINT", "RATE", None))
    if rate and np.isfinite(head_rate) and head_rate > 0 and abs(rate - head_rate) > 1e-4 * head_rate:
        raise C3DReadError(f"{path}: POINT:RATE {rate:g} Hz disagrees with the header's frame rate "
                           f"{head_rate:g} Hz (inconsistent rates, not marker gaps)")
    analog_rate = scalar(param(params, "ANALOG", "RATE", None))
    if analog_rate and rate and per_frame > 0 and abs(analog_rate - per_frame * rate) > 1e-4 * analog_rate:
        raise C3DReadError(f"{path}: ANALOG:RATE {analog_rate:g} Hz disagrees with the header's {per_frame} "
                           f"analog samples per frame at {rate:g} Hz ({per_frame * rate:g} Hz)")


def expected_size_bytes(head: bytes, params: dict) -> int:
    """File size promised by the raw header (ezc3d pads or shortens a truncated file instead
    of failing, so this is checked here). Header words (16-bit): 2 = points, 3 = analog
    values per frame, 4/5 = first/last frame, 9 = first data block; ``TRIAL:ACTUAL_*_FIELD``
    replace 4/5 when present (long trials overflow 16 bits)."""
    import struct

    processor = head[512 + 3] if len(head) > 515 else 84
    endian = ">" if processor == 86 else "<"
    n_points, n_analog, first, last = struct.unpack(endian + "4H", head[2:10])
    start_block = struct.unpack(endian + "H", head[16:18])[0]
    start_field = param(params, "TRIAL", "ACTUAL_START_FIELD")
    end_field = param(params, "TRIAL", "ACTUAL_END_FIELD")
    # TRIAL:ACTUAL_* only matter when the 16-bit header words overflow (last frame 65535);
    # a file cropped by a tool that left them stale is sized by its header.
    if start_field is not None and end_field is not None and len(start_field) == 2 and last == 65535:
        first = int(start_field[0]) + 65536 * int(start_field[1])
        last = int(end_field[0]) + 65536 * int(end_field[1])
    # Storage format = sign of the header's scale factor (words 7-8), as ezc3d reads it; some
    # writers (Kistler BioWare) store integers with POINT:SCALE = -1. DEC floats: the parameter.
    if processor == 85:
        scale = scalar(param(params, "POINT", "SCALE", [-1.0])) or -1.0
    else:
        scale = struct.unpack(endian + "f", head[12:16])[0]
    bytes_per_value = 4 if scale < 0 else 2
    n_frames = max(0, last - first + 1)
    return (start_block - 1) * 512 + n_frames * (4 * n_points + n_analog) * bytes_per_value
