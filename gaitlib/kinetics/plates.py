"""The force plates under the feet: whether a trial has loaded plates, which plate carries
which foot per contact (a treadmill belt, or an overground plate stepped on by both feet in
turn), and each foot's measured wrench at the kinematics' times."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from gaitlib.core.errors import GaitlibError, ParameterError, PlateAssignmentError
from gaitlib.io.forceplates import ForcePlate
from gaitlib.io.trial import Trial
from gaitlib.kinetics.wrench import Wrench
from gaitlib.motion import events as gevents
from gaitlib.motion.signal import butterworth_filter_runs

__all__ = [
    "MeasuredFeet",
    "assign_plates",
    "check_plates_for",
    "lowpass_plates",
    "measured_feet",
    "excluded_plate_windows",
    "shared_plate_contacts",
    "plate_wrench",
    "NoPlatesError",
    "plates_loaded",
    "plate_assignment",
    "foot_plate_wrenches",
]


def plate_wrench(plate: ForcePlate, t_s: np.ndarray, t_plate_s: np.ndarray) -> Wrench:
    """A plate's wrench (about its origin) linearly interpolated at ``t_s``."""
    F = np.column_stack([np.interp(t_s, t_plate_s, plate.force_N[:, i]) for i in range(3)])
    M = np.column_stack([np.interp(t_s, t_plate_s, plate.moment_Nm[:, i]) for i in range(3)])
    return Wrench(F, M, np.broadcast_to(plate.origin_m, F.shape).copy())


SIDES = ("left", "right")


class NoPlatesError(GaitlibError, ValueError):
    """A plate-based sharing method was asked for a trial without force plates."""


def plates_loaded(trial: Trial, *, threshold_N: float = 20.0) -> bool:
    """Whether any plate of the trial carries a vertical load above ``threshold_N`` (a file
    whose plates recorded zeros, e.g. unconnected amplifiers, counts as having none)."""
    return any(np.nanmax(np.abs(p.force_N[:, 2]), initial=0.0) > threshold_N for p in trial.plates)


def plate_assignment(trial: Trial, *, threshold_N: float = 20.0) -> dict[str, tuple[tuple[int, np.ndarray | None], ...]]:
    """Which plates carry each foot, per contact.

    A plate whose contacts (:func:`gaitlib.motion.events.plate_contacts`) all belong to one foot
    carries that foot throughout (a belt of a split-belt treadmill); a plate stepped on by
    both feet in turn (an overground walkway) gives each contact's samples to the foot of
    that contact. A foot on two plates at once gets their sum (:func:`foot_plate_wrenches`).
    Contacts shared by both feet at once are excluded from the sharing by :func:`run_ida`.

    Returns
    -------
    dict
        ``{side: ((plate index, analog-sample mask (n_samples,) or None for the whole
        plate), …)}``.

    Raises
    ------
    PlateAssignmentError
        A foot has no plate contact at all.
    """
    contacts = gevents.plate_contacts(trial, threshold_N=threshold_N)
    out: dict[str, list] = {s: [] for s in SIDES}
    for plate in trial.plates:
        own = [c for c in contacts if c.plate == plate.index]
        sides = sorted({c.side for c in own})
        if len(sides) == 1:
            out[sides[0]].append((plate.index, None))
            continue
        for s in sides:
            mask = np.zeros(len(plate.force_N), dtype=bool)
            for c in own:
                if c.side == s:
                    mask[c.first:c.last + 1] = True
            out[s].append((plate.index, mask))
    for s in SIDES:
        if not out[s]:
            found = ", ".join(f"plate {c.plate + 1} {c.side} at {trial.analog_time_s[c.first]:.2f} s"
                              for c in contacts) or "none"
            raise PlateAssignmentError(f"{trial.path}: no force-plate contact of the {s} foot (contacts: {found}); "
                                       "CFP sharing needs each foot on a plate — use STA or ignore the plates")
    return {s: tuple(v) for s, v in out.items()}


def foot_plate_wrenches(trial: Trial, assignment: dict[str, tuple[tuple[int, np.ndarray | None], ...]],
                        t_s: np.ndarray, *, marker_rate: bool = True) -> dict[str, Wrench]:
    """Each foot's measured wrench at times ``t_s`` (s): the sum of its plates of
    :func:`plate_assignment`, each masked to that foot's contacts; moments about the first
    plate's origin. ``marker_rate``: resample the plates to the marker rate first (as
    :func:`run_ida`), else interpolate the analog samples (as :func:`resample_ida`)."""
    factor = int(round(trial.analog_rate_hz / trial.marker_rate_hz)) if marker_rate else 1
    t_plate = trial.time_s if marker_rate else trial.analog_time_s
    out = {}
    for side, plates in assignment.items():
        total = None
        for k, mask in plates:
            plate = trial.plates[k]
            if mask is not None:
                plate = replace(plate, force_N=plate.force_N * mask[:, None], moment_Nm=plate.moment_Nm * mask[:, None])
            if factor > 1:
                plate = plate.resampled(factor)
            w = plate_wrench(plate, t_s, t_plate)
            total = w if total is None else total + w
        out[side] = total
    return out


#: Sharing methods that need loaded plates, and those of them that need each foot on a plate.
_PLATE_METHODS = ("plates", "cfp", "cfp1")
_ASSIGNED_METHODS = ("cfp", "cfp1")


def check_plates_for(trial: Trial, methods: tuple[str, ...]) -> bool:
    """Whether the trial has loaded plates (:func:`plates_loaded`); raises
    :class:`NoPlatesError` when it has none and a plate-based sharing method is asked for."""
    has_plates = plates_loaded(trial)
    if not has_plates and any(m in _PLATE_METHODS for m in methods):
        what = "force plates that recorded any load" if trial.plates else "force plates"
        raise NoPlatesError(f"{trial.path}: the trial has no {what}, so plate-based sharing "
                            f"({', '.join(m for m in methods if m in _PLATE_METHODS)}) is impossible; only STA "
                            "(methods=('sta',)) works from kinematics alone")
    return has_plates


def assign_plates(trial: Trial, methods: tuple[str, ...]) -> dict | None:
    """:func:`plate_assignment` before any computing, so that a foot no plate carries fails CFP
    at once; with STA or the plate-driven method (which fills a foot off the plates from the
    kinematics) an unassignable trial gives None instead."""
    try:
        return plate_assignment(trial)
    except PlateAssignmentError:
        if any(m in _ASSIGNED_METHODS for m in methods):
            raise
        return None


@dataclass(frozen=True)
class MeasuredFeet:
    """Each foot's measured wrench (:func:`foot_plate_wrenches`, None without plates), the
    plate of each foot when each foot has one plate of its own (a split-belt treadmill; else
    None), and the contacts shared by both feet at once ``(start_s, end_s)``, which no method
    shares."""

    wrenches: dict[str, Wrench] | None
    plate_of_side: dict[str, int] | None
    excluded: tuple[tuple[float, float], ...]


def shared_plate_contacts(trial: Trial) -> tuple[tuple[float, float], ...]:
    """The plate contacts that carry both feet at once, ``(start_s, end_s)`` each
    (:func:`gaitlib.motion.events.contact_table`): no method shares a double support there by
    that plate, and no foot is plate-driven on it."""
    return tuple((c["start_s"], c["start_s"] + c["duration_s"])
                 for c in gevents.contact_table(trial) if c["shared"])


def excluded_plate_windows(trial: Trial) -> tuple[tuple[float, float], ...]:
    """The windows where no foot is plate-driven and no double support is shared by the
    plates, ``(start_s, end_s)`` each: the contacts carrying both feet at once
    (:func:`shared_plate_contacts`), then the spans where a plate's reading is unknown
    (non-finite samples and the contacts they touch,
    :func:`gaitlib.motion.events.nonfinite_plate_spans`; none on a clean file)."""
    return shared_plate_contacts(trial) + gevents.nonfinite_plate_spans(trial)


def measured_feet(trial: Trial, assignment: dict | None, t_s: np.ndarray, *, plate_lag_s: float = 0.0,
                  excluded: tuple[tuple[float, float], ...] = ()) -> MeasuredFeet:
    """The plates under the feet at the kinematics' times ``t_s`` (s), each plate sample read
    ``plate_lag_s`` later (:func:`gaitlib.kinetics.plate_agreement.plate_lag_scan`), by the
    contact assignment of :func:`plate_assignment` (None without one: no measured feet)."""
    if assignment is None:
        return MeasuredFeet(None, None, tuple(excluded))
    wrenches = foot_plate_wrenches(trial, assignment, t_s + plate_lag_s)
    by_side = {s: v[0][0] for s, v in assignment.items() if len(v) == 1 and v[0][1] is None} or None
    if by_side is not None and set(by_side) != set(SIDES):
        by_side = None
    return MeasuredFeet(wrenches, by_side, tuple(excluded))


def lowpass_plates(trial: Trial, cutoff_hz: float | None) -> Trial:
    """The trial with every plate's force and moment channels low-passed (4th-order zero-lag
    Butterworth at ``cutoff_hz``, each finite run on its own; :func:`gaitlib.motion.signal.butterworth_filter_runs`).

    Filtering the plates at the markers' cut-off avoids the impact artefacts that different
    cut-offs for kinematics and kinetics put into the joint moments (Kristianslund, Krosshaug
    and van den Bogert 2012, J Biomech 45:666–671). ``None`` returns the trial unchanged.

    Raises
    ------
    ParameterError
        A cut-off that is not between 0 and the analog Nyquist frequency.
    """
    if cutoff_hz is None or not trial.plates:
        return trial
    nyquist = 0.5 * trial.analog_rate_hz
    if not (np.isfinite(cutoff_hz) and 0.0 < cutoff_hz < nyquist):
        raise ParameterError(f"plate filter {cutoff_hz!r} Hz: must be between 0 and the analog Nyquist "
                             f"frequency ({nyquist:g} Hz)")
    plates = []
    for p in trial.plates:
        x = butterworth_filter_runs(np.column_stack([p.force_N, p.moment_Nm]), float(cutoff_hz), p.rate_hz)
        plates.append(replace(p, force_N=x[:, :3], moment_Nm=x[:, 3:]))
    return replace(trial, plates=tuple(plates))
