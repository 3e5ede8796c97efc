"""The C3D file itself: reading it with ezc3d, its parameters, rates and size, the analog
samples scaled as the C3D User Guide defines, and the unit tables that convert its values to
SI (the only place where mm, N·mm, volts and degrees are known).

Analog scaling (C3D User Guide, c3d.org, "Analog data – integer format" and "… floating-point
format"): every stored analog sample, integer or float, becomes

    real world value = (data value − ANALOG:OFFSET) × ANALOG:SCALE × ANALOG:GEN_SCALE

per channel, with ``OFFSET`` read as an unsigned integer when ``ANALOG:FORMAT`` is
``UNSIGNED`` (guide, "Notes for programmers – integer analog data"). :func:`read_c3d`
replaces ezc3d's analogs by these values read from the file's data section
(:func:`analog_values`): ezc3d 1.7.2 subtracts ``|OFFSET|``, which differs from the guide
for a negative offset.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gaitlib.core.errors import C3DFileError, C3DReadError, GaitlibWarning, UnitError

__all__ = [
    "ANGLE_TO_RAD",
    "COP_THRESHOLD_N",
    "FORCE_TO_N",
    "LENGTH_TO_M",
    "MOMENT_TO_NM",
    "POWER_TO_W",
    "UNLABELLED_PATTERN",
    "VOLTAGE_TO_V",
    "analog_values",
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


MOMENT_TO_NM = {"Nmm": 1e-3, "N.mm": 1e-3, "N·mm": 1e-3, "Nm": 1.0, "N.m": 1.0, "N·m": 1.0}


FORCE_TO_N = {"N": 1.0, "Newton": 1.0, "Newtons": 1.0}


#: Analog channels still in volts (force-plate channels before a type-4 ``CAL_MATRIX``).
VOLTAGE_TO_V = {"V": 1.0, "mV": 1e-3, "uV": 1e-6, "µV": 1e-6}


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


def check_frame_count(head: bytes, params: dict, n_read: int, path: Path) -> None:
    """Warn when ``POINT:FRAMES`` disagrees with the header's frame count (header words 4 and 5:
    first and last frame, 16-bit). ezc3d reads the number of frames ``POINT:FRAMES`` gives
    (the header's last frame overflows beyond 65535 frames, so the parameter is the one that
    holds on long trials); the warning names both counts and the one read."""
    import struct
    import warnings

    processor = head[512 + 3] if len(head) > 515 else 84
    first, last = struct.unpack((">" if processor == 86 else "<") + "2H", head[6:10])
    frames = scalar(param(params, "POINT", "FRAMES", [None]))
    if frames is None or last < first or last >= 65535:
        return
    header = last - first + 1
    if int(frames) % 65536 != header:  # a negative int16 POINT:FRAMES is its unsigned value
        warnings.warn(f"{path}: POINT:FRAMES {int(frames)} disagrees with the header's {header} frames "
                      f"({first}–{last}): {n_read} frames read, as POINT:FRAMES says (the parameter governs "
                      "on long trials, where the header's 16-bit last frame overflows); check the file's export",
                      GaitlibWarning, stacklevel=3)


def read_c3d(path: Path):
    """The file read by ezc3d, checked (header key, rates, size), with ``["data"]["analogs"]``
    replaced by :func:`analog_values` (the C3D guide's scaling)."""
    import ezc3d

    if path.is_dir():
        raise C3DFileError(f"{path}: is a directory, not a C3D file")
    if not path.exists():
        raise C3DFileError(f"C3D file not found: {path}")
    if not path.is_file():
        raise C3DFileError(f"{path}: is not a regular file (a device or pipe?), not a C3D file")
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
    check_frame_count(head, c3d["parameters"], int(c3d["data"]["points"].shape[2]), path)
    analogs = c3d["data"]["analogs"]
    if analogs.size:
        c3d["data"]["analogs"] = analog_values(path, head, c3d["parameters"], analogs.shape)
    return c3d


def _channel_parameter(params: dict, name: str, n: int, default: float) -> np.ndarray:
    """``ANALOG:<name>`` for ``n`` channels (continued in ``<name>2``, ``<name>3``… beyond 255
    channels, as the guide allows); missing entries take ``default``."""
    values: list[float] = []
    k = 1
    while True:
        v = param(params, "ANALOG", name if k == 1 else f"{name}{k}")
        if v is None:
            break
        values += list(np.asarray(v, dtype=float).ravel())
        k += 1
    out = np.full(n, float(default))
    m = min(n, len(values))
    out[:m] = values[:m]
    return out


def _dec_float32(raw: np.ndarray) -> np.ndarray:
    """DEC (VAX F) floats (processor 85) of the C3D data section → IEEE: the two 16-bit words
    swapped and the exponent lowered by 2 (a factor 4), as ezc3d reads them."""
    b = raw.view(np.uint8).reshape(-1, 4)
    out = np.empty_like(b)
    out[:, 0], out[:, 1], out[:, 2] = b[:, 2], b[:, 3], b[:, 0]
    out[:, 3] = np.where(b[:, 1] != 0, b[:, 1] - 1, b[:, 1])
    return out.reshape(-1).view("<f4")


def analog_values(path: Path, head: bytes, params: dict, shape: tuple[int, ...]) -> np.ndarray:
    """The analog channels in real-world units, ``(1, n_channels, n_samples)`` like ezc3d's.

    Read from the data section (header words 2, 3, 9, 10: points, analog values per frame,
    first data block, samples per frame; integer or float by the sign of the header's scale,
    Intel, DEC or MIPS by the processor byte) and scaled by the C3D User Guide's
    ``(data − OFFSET) × SCALE × GEN_SCALE`` (module docstring). ``shape`` is ezc3d's analogs
    shape, whose frame count (the header's, or ``TRIAL:ACTUAL_*`` on long trials) is kept.
    """
    import struct

    processor = head[512 + 3] if len(head) > 515 else 84
    endian = ">" if processor == 86 else "<"
    n_points, n_values = struct.unpack(endian + "2H", head[2:6])
    start_block = struct.unpack(endian + "H", head[16:18])[0]
    per_frame = struct.unpack(endian + "H", head[18:20])[0]
    if processor == 85:
        is_float = (scalar(param(params, "POINT", "SCALE", [-1.0])) or -1.0) < 0
    else:
        is_float = struct.unpack(endian + "f", head[12:16])[0] < 0
    n_channels, n_samples = int(shape[1]), int(shape[2])
    if per_frame == 0 or n_values != n_channels * per_frame or n_samples % per_frame:
        raise C3DReadError(f"{path}: the header's {n_values} analog values per frame do not hold "
                           f"{n_channels} channels × {per_frame} samples per frame")
    n_frames = n_samples // per_frame
    frame_len = 4 * n_points + n_values
    unsigned = str((param(params, "ANALOG", "FORMAT", [""]) or [""])[0]).strip().upper() == "UNSIGNED"
    if is_float:
        dtype = np.dtype(endian + "f4") if processor != 85 else np.dtype("<u4")
    else:
        dtype = np.dtype(endian + ("u2" if unsigned else "i2"))
    data = np.fromfile(path, dtype=dtype, count=n_frames * frame_len, offset=(start_block - 1) * 512)
    if data.size < n_frames * frame_len:
        raise C3DReadError(f"{path}: truncated data section ({data.size} of {n_frames * frame_len} values)")
    if is_float and processor == 85:
        data = _dec_float32(data)
    block = data.reshape(n_frames, frame_len)[:, 4 * n_points:].astype(float)
    raw = block.reshape(n_frames, per_frame, n_channels).reshape(n_samples, n_channels).T
    offset = _channel_parameter(params, "OFFSET", n_channels, 0.0)
    if unsigned:
        offset = np.mod(offset, 65536.0)
    scale = _channel_parameter(params, "SCALE", n_channels, 1.0)
    gen = scalar(param(params, "ANALOG", "GEN_SCALE", [1.0]))
    gen = 1.0 if gen is None else gen
    return ((raw - offset[:, None]) * (scale * gen)[:, None])[None]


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
