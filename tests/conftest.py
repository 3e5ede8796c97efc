"""Shared fixtures: the real trial (fetched once) and makers of modified / synthetic C3D files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gaitlib.io.data import trial_path as _trial_path
from gaitlib.io.trial import Trial, load_trial


@pytest.fixture(scope="session")
def trial_file() -> Path:
    return _trial_path()


@pytest.fixture(scope="session")
def fullbody_file() -> Path:
    """The full-body Plug-in-Gait walk of pyc3dsample (fetched and checksummed if missing)."""
    from gaitlib.io.data import fullbody_trial_path

    return fullbody_trial_path()


@pytest.fixture(scope="session")
def fullbody_trial(fullbody_file: Path) -> Trial:
    return load_trial(fullbody_file)


@pytest.fixture(scope="session")
def trial(trial_file: Path) -> Trial:
    return load_trial(trial_file)


@pytest.fixture
def modified_c3d(tmp_path: Path, trial_file: Path) -> Callable[[Callable], Path]:
    """``modified_c3d(edit)`` → path of a copy of the real trial after ``edit(c3d)``."""
    import ezc3d

    def make(edit: Callable, name: str = "modified.c3d") -> Path:
        c = ezc3d.c3d(str(trial_file))
        edit(c)
        out = tmp_path / name
        c.write(str(out))
        return out

    return make


def write_synthetic_c3d(
    path: Path,
    *,
    markers_mm: dict[str, np.ndarray],
    rate_hz: float = 100.0,
    analog_ratio: int = 10,
    plate_corners_mm: np.ndarray | None = None,
    plate_origin_mm: np.ndarray | None = None,
    plate_wrench_local: np.ndarray | None = None,
    moment_unit: str = "Nmm",
    mass_kg: float | None = 70.0,
) -> Path:
    """Write a small C3D with given markers (n_frames, 3) in mm and one type-2 plate whose six
    channels hold ``plate_wrench_local`` (n_analog, 6): Fx Fy Fz in N, Mx My Mz in
    ``moment_unit``, in plate axes."""
    import ezc3d

    labels = list(markers_mm)
    n = len(next(iter(markers_mm.values())))
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, len(labels), n))
    for j, lab in enumerate(labels):
        pts[:3, j] = markers_mm[lab].T
    c["data"]["points"] = pts
    if plate_wrench_local is not None:
        c["parameters"]["ANALOG"]["RATE"]["value"] = [rate_hz * analog_ratio]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
        c["parameters"]["ANALOG"]["UNITS"]["value"] = ["N", "N", "N", moment_unit, moment_unit, moment_unit]
        c["data"]["analogs"] = plate_wrench_local.T[None].astype(float)
        c.add_parameter("FORCE_PLATFORM", "USED", [1])
        c.add_parameter("FORCE_PLATFORM", "TYPE", [2])
        c.add_parameter("FORCE_PLATFORM", "CORNERS", np.asarray(plate_corners_mm, float).T.reshape(3, 4, 1))
        c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.asarray(plate_origin_mm, float).reshape(3, 1))
        c.add_parameter("FORCE_PLATFORM", "CHANNEL", np.arange(1, 7, dtype=float).reshape(6, 1))
    if mass_kg is not None:
        c.add_parameter("PROCESSING", "Bodymass", [float(mass_kg)])
        c.add_parameter("PROCESSING", "Height", [1800.0])
    c.write(str(path))
    return path


@pytest.fixture(scope="session")
def trial_ida(trial):
    """The whole Chapter 4 chain on the real trial (about 3 s), the thesis's STA (no support
    clamp), as chapters 03, 05 and 06 run it."""
    from gaitlib.kinetics.pipeline import run_ida

    return run_ida(trial, methods=("cfp", "cfp1", "sta"), support_clamp=False)


@pytest.fixture(scope="session")
def dask_client():
    """One 2-worker Dask ``LocalCluster`` in this process (threads, no dashboard) and a client
    on it, shared by every test that needs a cluster (starting one costs seconds)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with distributed.Client(cluster, set_as_default=False) as client:
            yield client


def patch_c3d_parameter(path: Path, group: str, name: str, values) -> None:
    """Overwrite the values of an existing parameter of a C3D file in place (same type and
    number of values), walking the parameter section as the C3D User Guide lays it out: from
    the block named by header byte 1, records of [name length (int8, < 0 = locked), id (int8,
    < 0 = group), name, offset to the next record (int16)] then, for a parameter, [type (int8:
    -1 char, 1 byte, 2 int16, 4 float32), number of dimensions, dimensions (uint8), data].
    Used where ezc3d's writer cannot set a parameter (it writes ``ANALOG:OFFSET`` as zeros)."""
    import struct

    buf = bytearray(Path(path).read_bytes())
    if buf[512 * (buf[0] - 1) + 3] != 84:
        raise ValueError(f"{path}: only Intel C3D files are patched")
    pos = 512 * (buf[0] - 1) + 4
    groups, params = {}, {}
    while True:
        n_chars = abs(struct.unpack_from("<b", buf, pos)[0])
        gid = struct.unpack_from("<b", buf, pos + 1)[0]
        if n_chars == 0:
            break
        label = buf[pos + 2:pos + 2 + n_chars].decode("ascii").upper()
        nxt = struct.unpack_from("<h", buf, pos + 2 + n_chars)[0]
        body = pos + 4 + n_chars
        if gid < 0:
            groups[-gid] = label
        else:
            params[(gid, label)] = body
        if nxt == 0:
            break
        pos = pos + 2 + n_chars + nxt
    gid = next(k for k, v in groups.items() if v == group.upper())
    body = params[(gid, name.upper())]
    ptype, ndims = struct.unpack_from("<bB", buf, body)
    dims = buf[body + 2:body + 2 + ndims]
    count = int(np.prod(list(dims))) if ndims else 1
    fmt = {1: "b", 2: "h", 4: "f"}[ptype]
    vals = np.asarray(values).ravel(order="F")
    if vals.size != count:
        raise ValueError(f"{group}:{name} holds {count} values, {vals.size} given")
    struct.pack_into("<" + fmt * count, buf, body + 2 + ndims,
                     *[float(v) if fmt == "f" else int(v) for v in vals])
    Path(path).write_bytes(bytes(buf))


def resample_c3d(src: Path, dst: Path, rate_hz: float, analog_rate_hz: float) -> Path:
    """A copy of a real C3D resampled to another point rate (and an analog rate that is a whole
    multiple of it, as the C3D format needs): every point linearly interpolated at the new
    frame times (a sample next to a gap stays a gap), every analog channel at the new sample
    times, the first frame the first new instant within the original; events keep their times."""
    import ezc3d

    c = ezc3d.c3d(str(src))
    p = c["parameters"]
    r0, a0 = float(p["POINT"]["RATE"]["value"][0]), float(p["ANALOG"]["RATE"]["value"][0])
    f0 = int(c["header"]["points"]["first_frame"])
    pts = c["data"]["points"]
    n = pts.shape[2]
    t = (f0 + np.arange(n)) / r0
    k0, k1 = int(np.ceil(t[0] * rate_hz - 1e-9)), int(np.floor(t[-1] * rate_hz + 1e-9))
    tn = np.arange(k0, k1 + 1) / rate_hz
    near = np.clip(np.round((tn - t[0]) * r0).astype(int), 0, n - 1)
    new = np.ones((4, pts.shape[1], len(tn)))
    for j in range(pts.shape[1]):
        ok = np.isfinite(pts[:3, j]).all(axis=0)
        for i in range(3):
            y = np.interp(tn, t[ok], pts[i, j, ok]) if ok.sum() >= 2 else np.full(len(tn), np.nan)
            y[~ok[near]] = np.nan
            new[i, j] = y
    an = c["data"]["analogs"][0]
    ta = f0 / r0 + np.arange(an.shape[1]) / a0
    per_frame = int(round(analog_rate_hz / rate_hz))
    tna = tn[0] + np.arange(len(tn) * per_frame) / analog_rate_hz
    c["data"]["points"] = new
    c["data"]["analogs"] = np.array([np.interp(tna, ta, ch) for ch in an])[None]
    del c["data"]["meta_points"]
    p["POINT"]["RATE"]["value"] = np.array([float(rate_hz)])
    p["ANALOG"]["RATE"]["value"] = np.array([float(analog_rate_hz)])
    c["header"]["points"]["first_frame"] = k0
    c.write(str(dst))
    return dst
