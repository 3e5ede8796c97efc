"""From marker trajectories to the targets of the consistency solve: the marker filter (SSA,
Butterworth or none; thesis Section 4.3.1) and the protocol's joint-centre and axis rules
evaluated on the filtered markers (:func:`joint_targets`)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gaitlib.body.anthropometry import trial_geometry
from gaitlib.core.errors import ParameterError
from gaitlib.io.trial import Trial
from gaitlib.motion.signal import butterworth_filter_runs, ssa_filter_runs, thesis_ssa_at
from gaitlib.protocols.joint_centres import JointCentres, joint_centres
from gaitlib.protocols.protocol import Protocol, ResolvedProtocol, resolve_protocol
from gaitlib.protocols.targets import Targets

__all__ = [
    "parse_filter",
    "filter_markers",
    "joint_targets",
]


FILTERS = ("ssa", "butterworth:HZ", "none")


def parse_filter(spec: str | None) -> tuple[str, float | None]:
    """``"ssa"`` (thesis, default), ``"butterworth:HZ"`` (4th-order zero-lag low-pass at HZ),
    ``"none"`` → (kind, cut-off in Hz or None)."""
    spec = "ssa" if spec is None else str(spec).strip().lower()
    if spec in ("ssa", "none"):
        return spec, None
    if spec.startswith("butterworth:"):
        try:
            hz = float(spec.split(":", 1)[1])
        except ValueError:
            hz = float("nan")
        if not hz > 0:
            raise ParameterError(f"filter {spec!r}: the Butterworth cut-off must be a positive number of Hz")
        return "butterworth", hz
    raise ParameterError(f"unknown filter {spec!r}; use one of {', '.join(FILTERS)}")


def filter_markers(markers: Mapping[str, np.ndarray], *, filter: str | None, rate_hz: float,
                   ssa: Mapping[str, int] | None = None) -> dict[str, np.ndarray]:
    """Filter marker trajectories (n, 3) with the chosen filter, each contiguous run of
    valid frames on its own (gaps stay NaN; runs too short to filter are kept raw)."""
    kind, hz = parse_filter(filter)
    if kind == "none" or not markers:
        return dict(markers)
    stacked = np.stack(list(markers.values()), axis=1)
    if kind == "ssa":
        opts = thesis_ssa_at(rate_hz) if ssa is None else dict(ssa)
        filt = ssa_filter_runs(stacked, **opts) if opts else stacked
    else:
        filt = butterworth_filter_runs(stacked, hz, rate_hz)
    return {k: filt[:, i] for i, k in enumerate(markers)}


def joint_targets(
    trial: Trial,
    *,
    protocol: str | Protocol | ResolvedProtocol | None = None,
    filter: str | None = "ssa",
    lumbar_dz_m: float | None = None,
    ssa: Mapping[str, int] | None = None,
    params: Mapping[str, float] | None = None,
    mass_kg: float | None = None,
    height_m: float | None = None,
) -> tuple[Targets, JointCentres]:
    """Joint centres and segment axes of the trial from filtered markers (Section 4.3.1).

    Parameters
    ----------
    trial : Trial
    protocol : str, Protocol or ResolvedProtocol, optional
        Default: detected from the trial's labels (:func:`gaitlib.protocols.protocol.detect_protocol`).
    filter : {"ssa", "butterworth:HZ", "none"}
        Marker filter (thesis: SSA, window 10 samples at 100 Hz — 0.1 s at any rate —, 2
        components, 3 passes; see ``ssa``, whose window is in samples).
    lumbar_dz_m : float, optional
        HBM2 only (``trial_template`` builder): height of the lumbar joint J1 above the
        hip-centre midpoint along the pelvis w axis; default the de Leva lower-trunk length
        for the subject's height, so that J1 sits where the trial model's pelvis ends.
    params : mapping, optional
        Subject parameters overriding the C3D ``PROCESSING`` values
        (:func:`gaitlib.body.subject.protocol_parameters`).

    Returns
    -------
    Targets, JointCentres
        Points and axes of every protocol target (NaN where a needed marker is missing).
    """
    resolved = protocol if isinstance(protocol, ResolvedProtocol) else resolve_protocol(trial, protocol)
    ms = resolved.markerset
    raw = {mid: trial.marker(lab) for mid, lab in resolved.label_of.items()}
    markers = filter_markers(raw, filter=filter, rate_hz=trial.marker_rate_hz, ssa=ssa)
    height = trial.subject.require_height() if height_m is None else float(height_m)
    if resolved.protocol.builder == "trial_template":
        if lumbar_dz_m is None:
            lumbar_dz_m = trial_geometry(height).pelvis_height_m
        values = {"lumbar_dx": 0.0, "lumbar_dz": float(lumbar_dz_m)}
    else:
        from gaitlib.body.subject import protocol_parameters

        mass = trial.subject.mass_kg if mass_kg is None else float(mass_kg)
        values, _ = protocol_parameters(resolved, trial.subject.processing, height_m=height,
                                        mass_kg=mass if mass else float("nan"), overrides=params,
                                        path=str(trial.path), markers=raw)
    values["height_m"] = height
    jc = joint_centres(ms, markers, params={**values, **dict(params or {})})
    spec = resolved.protocol.targets()
    points = {t.source: jc.joint(t.source) if t.source in ms.joints else jc.values[t.source]
              for t in spec if t.kind == "point"}
    axes = {t.source: jc.axes(t.source) for t in spec if t.kind == "axes"}
    return Targets(trial.time_s, points, axes), jc
