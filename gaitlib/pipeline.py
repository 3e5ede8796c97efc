"""The whole inverse-dynamics chain of Chapter 4 on one C3D trial.

markers → SSA → joint centres and axes → subject model → kinematic consistency → independent
coordinates → SSA → splines → (q, v, a) → RNEA (G̃) → sharing (CFP / CFP1 / STA) → joint
torques. :func:`run_ida` returns every intermediate result so the chapter and the CLI use
the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import pinocchio as pin

from gaitlib import events as gevents
from gaitlib.consistency import (
    ConsistencyResult,
    SubjectModel,
    Targets,
    fit_subject_model,
    independent_coordinates,
    joint_targets,
    parse_filter,
    raw_segment_lengths,
    resolve_protocol,
    solve_consistency,
    state_from_independent,
)
from gaitlib.dynamics import (
    ANKLE_FRAME,
    IDAResult,
    Motion,
    Phase,
    SharingResult,
    frame_positions,
    inverse_dynamics,
    joint_torques,
    plate_wrench,
    rmse,
    share_trial,
    support_phases,
)
from gaitlib.errors import EventError, GaitlibError, PlateAssignmentError
from gaitlib.io import Trial
from gaitlib.protocol import Protocol, ResolvedProtocol
from gaitlib.sharing import Wrench
from gaitlib.signal import THESIS_SSA, SplineTrajectory, fit_spline, ssa_filter

__all__ = [
    "COMPONENTS",
    "add_sharing",
    "stride_curves",
    "write_stride_csv",
    "clean_single_supports",
    "double_support_curves",
    "foot_plate_wrenches",
    "ida_speed_ratio",
    "pig_comparison",
    "pig_knee_centre_offset_mm",
    "plate_lag_scan",
    "refine_events_with_plates",
    "resample_ida",
    "NoPlatesError",
    "plate_assignment",
    "plates_loaded",
    "TrialIDA",
    "run_ida",
    "sharing_rmse_table",
    "smooth_coordinates",
    "table_4_1_rmse",
    "thesis_windows",
    "total_wrench_table",
    "total_wrench_thesis_window",
]

COMPONENTS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
SIDES = ("left", "right")


class NoPlatesError(GaitlibError, ValueError):
    """A plate-based sharing method was asked for a trial without force plates."""


@dataclass(frozen=True)
class TrialIDA:
    """Everything :func:`run_ida` computed (see the module docstring for the chain)."""

    trial: Trial
    targets: Targets
    subject: SubjectModel
    consistency: ConsistencyResult
    z_spline: SplineTrajectory
    motion: Motion
    ida: IDAResult
    plates: dict[str, Wrench] | None
    phases: tuple[Phase, ...]
    excluded: tuple[tuple[float, float], ...]
    sharing: dict[str, SharingResult]
    torques: dict[str, np.ndarray]
    plate_of_side: dict[str, int] | None = None
    protocol: ResolvedProtocol | None = None
    plate_assignment: dict[str, tuple[tuple[int, np.ndarray | None], ...]] | None = None

    @property
    def model(self) -> pin.Model:
        return self.subject.model

    def ground_total(self) -> Wrench:
        """G̃ about the ground projection of the lumbar joint."""
        return self.ida.total.at(self.ida.ground_point_m)

    def plates_total(self) -> Wrench:
        """Sum of both plates about the same point."""
        if self.plates is None:
            raise NoPlatesError(f"{self.trial.path}: no force plates")
        return (self.plates["left"] + self.plates["right"]).at(self.ida.ground_point_m)

    def phase_mask(self, phase: Phase) -> np.ndarray:
        t = self.motion.t_s
        return (t >= phase.start_s) & (t <= phase.end_s)

    @cached_property
    def ankle_m(self) -> dict[str, np.ndarray]:
        """Ankle joint centre of each foot over the motion, (n, 3) (computed once)."""
        return {side: frame_positions(self.model, self.motion.q, ANKLE_FRAME[side]) for side in SIDES}

    def foot_wrench_at_ankle(self, method: str, side: str) -> Wrench:
        """A method's wrench on one foot, moment about that foot's ankle joint centre."""
        return self.sharing[method].feet[side].at(self.ankle_m[side])

    def plate_at_ankle(self, side: str) -> Wrench:
        if self.plates is None:
            raise NoPlatesError(f"{self.trial.path}: no force plates")
        return self.plates[side].at(self.ankle_m[side])


def plates_loaded(trial: Trial, *, threshold_N: float = 20.0) -> bool:
    """Whether any plate of the trial carries a vertical load above ``threshold_N`` (a file
    whose plates recorded zeros, e.g. unconnected amplifiers, counts as having none)."""
    return any(np.nanmax(np.abs(p.force_N[:, 2]), initial=0.0) > threshold_N for p in trial.plates)


def plate_assignment(trial: Trial, *, threshold_N: float = 20.0) -> dict[str, tuple[tuple[int, np.ndarray | None], ...]]:
    """Which plates carry each foot, per contact.

    A plate whose contacts (:func:`gaitlib.events.plate_contacts`) all belong to one foot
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


def refine_events_with_plates(trial: Trial, *, window_s: float = 0.06) -> tuple:
    """The trial's events moved to the hybrid detector's events (plate threshold crossings
    where a plate carries one foot, bias-corrected kinematics where it is shared:
    :func:`gaitlib.events.detect_events_hybrid`).

    Each stored event with a matching detected event (same foot and kind, within
    ``window_s``) takes the detected time. Events without one (none on the real trial since
    the hybrid detector) are shifted by the median offset of the matched events of the same
    kind, so that every event refers to the same 20 N criterion.

    Why: the CFP sharing switches from one foot to two at the leading foot's strike and back
    at the trailing foot's toe off, and the single supports give the whole wrench to one foot.
    On this trial the stored foot offs come about 25 ms before the plate unloads; switching
    there makes each foot's wrench jump by up to 80 N, and a "single support" that begins
    while the other foot still pushes puts that push on the stance ankle.
    """
    detected = gevents.detect_events_hybrid(trial, foot_off="unload")
    matched, unmatched = [], []
    for e in trial.events:
        cands = [d for d in detected if d.side == e.side and d.kind == e.kind and abs(d.time_s - e.time_s) <= window_s]
        if cands:
            d = min(cands, key=lambda d: abs(d.time_s - e.time_s))
            matched.append((e, d))
        else:
            unmatched.append(e)
    shift = {kind: float(np.median([d.time_s - e.time_s for e, d in matched if e.kind == kind]))
             for kind in {e.kind for e, _ in matched}}
    out = [d for _, d in matched]
    for e in unmatched:
        dt = shift.get(e.kind, 0.0)
        out.append(replace(e, time_s=e.time_s + dt,
                           frame=int(round((e.time_s + dt) * trial.marker_rate_hz)) - trial.first_frame))
    return tuple(sorted(out, key=lambda e: e.time_s))


def smooth_coordinates(t_s: np.ndarray, z: np.ndarray, *, filter: str = "ssa", ssa: dict | None = None,
                       spline_rmse_tolerance: float = 1e-5) -> SplineTrajectory:
    """The offline smoothing of the independent coordinates (thesis Section 4.3.2): SSA
    again on z when the marker filter is ``"ssa"`` (options ``ssa``, default
    :data:`gaitlib.signal.THESIS_SSA`), then quintic smoothing splines within
    ``spline_rmse_tolerance`` (m and rad) whose analytic derivatives give ż and z̈."""
    opts = dict(THESIS_SSA) if ssa is None else dict(ssa)
    zf = ssa_filter(z, **opts).filtered if opts and parse_filter(filter)[0] == "ssa" else z
    return fit_spline(t_s, zf, rmse_tolerance=spline_rmse_tolerance)


def run_ida(
    trial: Trial,
    *,
    protocol: str | Protocol | None = None,
    bsp: str = "de_leva",
    filter: str = "ssa",
    model: str = "auto",
    methods: tuple[str, ...] = ("cfp", "cfp1", "sta"),
    mass_kg: float | None = None,
    height_m: float | None = None,
    params: dict | None = None,
    ssa: dict | None = None,
    spline_rmse_tolerance: float = 1e-5,
    plate_lag_s: float = 0.0,
) -> TrialIDA:
    """Run the Chapter 4 chain on a trial of any shipped (or given) protocol.

    Parameters
    ----------
    trial : Trial
    protocol : str or Protocol, optional
        ``"hbm2"``, ``"thesis37"``, ``"pig_lower"``, ``"pig_full"``, a TOML path, or
        ``None``/``"auto"``: detected from the labels (:func:`gaitlib.protocol.detect_protocol`).
    bsp : str
        Body-segment parameters (:mod:`gaitlib.subject`): ``"de_leva"`` (default),
        ``"thesis_table_3_4"`` or a TOML file.
    filter : {"ssa", "butterworth:HZ", "none"}
        Marker filter; with ``"ssa"`` the independent coordinates z are SSA-filtered again
        before the splines, as the thesis does (Section 4.3.2).
    model : {"auto", "measured", "trial_template"}
        Model builder: the protocol's own (``auto``), the generic one from the subject's
        measured joint centres, or HBM2's trial template.
    methods : tuple of {"cfp", "cfp1", "sta"}
        Sharing methods to run. CFP and CFP1 need force plates (:class:`NoPlatesError`
        otherwise); STA needs only kinematics and the events.
    mass_kg, height_m : float, optional
        Override the subject data of the file.
    params : dict, optional
        Protocol subject parameters (e.g. ``{"knee_width_r": 0.105}``) overriding PROCESSING;
        thesis Table 3.2 symbols (``A5`` …) also feed ``bsp="vaughan"``.
    ssa : dict, optional
        SSA options (thesis default: window 10, 2 components, 3 passes).

    Frames where a body's pose could not be measured (a marker it needs is missing:
    ``consistency.undetermined_frames``) get NaN torques; nothing is invented there.

    With force plates, the support phases use the events refined to the plate threshold
    crossings (:func:`refine_events_with_plates`).
    spline_rmse_tolerance : float
        Residual bound of the smoothing splines of z (m or rad); the thesis's ``spaps``
        tolerance kept the RMSE below 0.001 % of the data.
    plate_lag_s : float
        Read each plate sample this much later than the kinematics (s; see
        :func:`plate_lag_scan`, about +0.01 s on the treadmill trial). Default 0: as recorded.
    """
    has_plates = plates_loaded(trial)
    if not has_plates and any(m in ("cfp", "cfp1") for m in methods):
        what = "force plates that recorded any load" if trial.plates else "force plates"
        raise NoPlatesError(f"{trial.path}: the trial has no {what}, so CFP sharing is "
                            "impossible; only STA (methods=('sta',)) works from kinematics alone")
    if not trial.events:
        raise EventError(f"{trial.path}: the trial has no gait events; detect them first "
                         "(gaitlib.events.detect_events_hybrid) and pass a trial with events")
    from gaitlib.checks import check_lateral_medial, check_segment_lengths, check_subject

    check_subject(trial, mass_kg=mass_kg, height_m=height_m)
    resolved = resolve_protocol(trial, protocol)
    check_lateral_medial(trial, resolved)
    assignment = None
    if has_plates:  # before any computing: a plate that no foot touches fails CFP at once
        try:
            assignment = plate_assignment(trial)
        except PlateAssignmentError:
            if any(m in ("cfp", "cfp1") for m in methods):
                raise
            # STA needs no plates: they only serve as a reference
    if model != "auto":
        resolved = replace(resolved, protocol=resolved.protocol.with_builder(model))
    targets, centres = joint_targets(trial, protocol=resolved, filter=filter, ssa=ssa, params=params,
                                     mass_kg=mass_kg, height_m=height_m)
    try:
        lengths = raw_segment_lengths(targets)
    except KeyError:  # a protocol without thighs and shanks
        lengths = {}
    check_segment_lengths(lengths, path=trial.path)
    measured = {k: v for k, v in (params or {}).items() if k[:1] == "A" and k[1:].isdigit()}
    subject = fit_subject_model(trial, targets, centres, protocol=resolved, bsp=bsp, mass_kg=mass_kg,
                                height_m=height_m, measurements=measured)
    cons = solve_consistency(subject.model, targets, subject.targets)
    z = independent_coordinates(subject.model, cons.q)
    spline = smooth_coordinates(trial.time_s, z, filter=filter, ssa=ssa, spline_rmse_tolerance=spline_rmse_tolerance)
    t = trial.time_s
    q, v, a = state_from_independent(subject.model, spline.position(t), spline.velocity(t), spline.acceleration(t))
    motion = Motion(t, q, v, a)
    ida = inverse_dynamics(subject.model, motion)
    events = refine_events_with_plates(trial) if has_plates else trial.events
    phases = tuple(support_phases(events))
    plates = by_side = None
    excluded: tuple[tuple[float, float], ...] = ()
    if assignment is not None:
        plates = foot_plate_wrenches(trial, assignment, t + plate_lag_s)
        by_side = {s: v[0][0] for s, v in assignment.items() if len(v) == 1 and v[0][1] is None} or None
        if by_side is not None and set(by_side) != set(SIDES):
            by_side = None
        excluded = tuple((c["start_s"], c["start_s"] + c["duration_s"])
                         for c in gevents.contact_table(trial) if c["shared"])
    sharing = {m: share_trial(ida, motion, subject.model, plates or {}, phases, method=m, excluded=excluded)
               for m in methods}
    torques = {m: joint_torques(subject.model, motion, s.feet, motion_torques=ida.tau_tilde) for m, s in sharing.items()}
    held = cons.undetermined_frames
    if held.any():
        for tau in torques.values():
            tau[held] = np.nan
    return TrialIDA(trial=trial, targets=targets, subject=subject, consistency=cons, z_spline=spline,
                    motion=motion, ida=ida, plates=plates, phases=phases, excluded=excluded,
                    sharing=sharing, torques=torques, plate_of_side=by_side, protocol=resolved,
                    plate_assignment=assignment)


def add_sharing(res: TrialIDA, method: str) -> TrialIDA:
    """``res`` with one more sharing method (and its joint torques), e.g. ``"sta_as_printed"``,
    computed on the same motion, plates, phases and exclusions as :func:`run_ida`."""
    sh = share_trial(res.ida, res.motion, res.model, res.plates or {}, res.phases, method=method, excluded=res.excluded)
    return replace(res, sharing={**res.sharing, method: sh},
                   torques={**res.torques, method: joint_torques(res.model, res.motion, sh.feet,
                                                                 motion_torques=res.ida.tau_tilde)})


def _stats(rows: list[np.ndarray]) -> dict[str, dict[str, float]]:
    arr = np.array(rows).reshape(-1, len(COMPONENTS))
    if not len(arr):
        return {c: {"mean": float("nan"), "sd": float("nan")} for c in COMPONENTS}
    return {c: {"mean": float(np.nanmean(arr[:, i])), "sd": float(np.nanstd(arr[:, i], ddof=1)) if len(arr) > 1 else 0.0}
            for i, c in enumerate(COMPONENTS)}


def total_wrench_table(res: TrialIDA) -> dict:
    """RMSE of G̃ against the sum of both plates, about the ground projection of J1, per
    stride (left foot strike to left foot strike) in single and in double support (analogue
    of thesis Table 4.1 / Fig. 4.8), with mean ± SD over strides.

    Returns
    -------
    dict
        ``{"per_stride": [{"start_s", "single": {comp: rmse}, "double": {…}}],
        "single_support": {comp: {"mean", "sd"}}, "double_support": {…}}``.
    """
    tot, fp = res.ground_total(), res.plates_total()
    g, p = tot.vector, fp.vector
    t = res.motion.t_s
    per, single, double = [], [], []
    for st in gevents.strides(res.trial.events, "left"):
        in_stride = (t >= st.start_s) & (t <= st.end_s)
        row = {"start_s": st.start_s}
        for kind, acc in (("single", single), ("double", double)):
            m = np.zeros_like(in_stride)
            for ph in res.phases:
                if ph.kind == kind:
                    m |= res.phase_mask(ph)
            m &= in_stride
            e = rmse(p[m], g[m])
            acc.append(e)
            row[kind] = dict(zip(COMPONENTS, map(float, e)))
        per.append(row)
    return {"per_stride": per, "single_support": _stats(single), "double_support": _stats(double)}


def thesis_windows(res: TrialIDA) -> list[tuple[Phase, Phase, Phase]]:
    """Every run single support → double support → single support of the trial: the window
    of the thesis's total-wrench comparison (Section 4.4, Fig. 4.7: from the toe off of one
    foot, through one double support, to the heel strike of the other foot)."""
    ph = res.phases
    return [(a, b, c) for a, b, c in zip(ph[:-2], ph[1:-1], ph[2:])
            if (a.kind, b.kind, c.kind) == ("single", "double", "single")]


def total_wrench_thesis_window(res: TrialIDA) -> dict:
    """RMSE of G̃ against the plate sum, about the ground projection of J1, on the thesis's
    window (:func:`thesis_windows`), one RMSE per window, mean ± SD over windows (the thesis's
    24.1 N in Fz is one such window). The sum of the two belt plates is the whole ground
    reaction even when a foot spans both belts, so no window is excluded.

    Returns
    -------
    dict
        ``{"per_window": [{"start_s", "end_s", comp: rmse}], "mean": {comp}, "sd": {comp}, "n_windows"}``.
    """
    g, p = res.ground_total().vector, res.plates_total().vector
    t = res.motion.t_s
    rows, per = [], []
    for a, _, c in thesis_windows(res):
        m = (t >= a.start_s) & (t <= c.end_s)
        e = rmse(p[m], g[m])
        rows.append(e)
        per.append({"start_s": a.start_s, "end_s": c.end_s, **dict(zip(COMPONENTS, map(float, e)))})
    st = _stats(rows)
    return {"per_window": per, "mean": {c: st[c]["mean"] for c in COMPONENTS},
            "sd": {c: st[c]["sd"] for c in COMPONENTS}, "n_windows": len(rows)}


def clean_single_supports(res: TrialIDA, *, threshold_N: float = 20.0) -> list[tuple[Phase, np.ndarray]]:
    """The frames of each single support in which the stance foot is alone on its own plate.

    A foot that lands across the belt gap loads the other foot's plate too; those frames are
    recognised in the data by the swinging foot's plate carrying ``threshold_N`` or more
    (the plate-contact threshold of :func:`gaitlib.events.detect_events_plates`).

    Returns
    -------
    list of (Phase, ndarray of bool (n,))
        One entry per single support with at least one such frame.
    """
    if res.plates is None:
        raise NoPlatesError(f"{res.trial.path}: no force plates")
    out = []
    for ph in res.phases:
        if ph.kind != "single":
            continue
        swing = SIDES[1] if ph.stance == SIDES[0] else SIDES[0]
        m = res.phase_mask(ph) & (np.abs(res.plates[swing].force_N[:, 2]) < threshold_N)
        if m.any():
            out.append((ph, m))
    return out


def table_4_1_rmse(res: TrialIDA) -> dict:
    """Analogue of thesis Table 4.1: in single support the stance foot carries G̃; its RMSE
    against that foot's own plate, moments about the stance ankle, over the frames of each
    single support where the foot is alone on its plate (:func:`clean_single_supports`),
    mean ± SD over the single supports of each stance foot.

    Returns
    -------
    dict
        ``{side: {comp: mean}, f"{side}_sd": {comp: sd}, "n_phases": {side: int}}``.
    """
    tot = res.ground_total()
    rows: dict[str, list[np.ndarray]] = {s: [] for s in SIDES}
    for ph, m in clean_single_supports(res):
        est = tot.at(res.ankle_m[ph.stance]).vector
        rows[ph.stance].append(rmse(res.plate_at_ankle(ph.stance).vector[m], est[m]))
    out: dict = {"n_phases": {s: len(v) for s, v in rows.items()}}
    for side, r in rows.items():
        st = _stats(r)
        out[side] = {c: st[c]["mean"] for c in COMPONENTS}
        out[f"{side}_sd"] = {c: st[c]["sd"] for c in COMPONENTS}
    return out


def sharing_rmse_table(res: TrialIDA) -> dict:
    """RMSE of each method's trailing and leading foot wrench against the measured plate of
    that foot, moments about the foot's ankle, over every double support the method shared
    (analogue of thesis Tables 4.2–4.3).

    Returns
    -------
    dict
        ``{method: {"trailing": {comp: mean}, "leading": {…}, "trailing_sd": …,
        "leading_sd": …, "n_double_supports": int, "per_double_support": [...]}}``.
    """
    out = {}
    ref = {s: res.plate_at_ankle(s).vector for s in SIDES}
    shared_by_all = [ph for ph in res.sharing[next(iter(res.sharing))].shared
                     if all(ph in s.shared for s in res.sharing.values())]
    for method in res.sharing:
        est = {s: res.foot_wrench_at_ankle(method, s).vector for s in SIDES}
        rows = {"trailing": [], "leading": []}
        per = []
        for ph in shared_by_all:
            m = res.phase_mask(ph)
            e_tr = rmse(ref[ph.trailing][m], est[ph.trailing][m])
            e_ld = rmse(ref[ph.leading][m], est[ph.leading][m])
            rows["trailing"].append(e_tr)
            rows["leading"].append(e_ld)
            per.append({"start_s": ph.start_s, "trailing": ph.trailing,
                        "trailing_rmse": dict(zip(COMPONENTS, map(float, e_tr))),
                        "leading_rmse": dict(zip(COMPONENTS, map(float, e_ld)))})
        st_tr, st_ld = _stats(rows["trailing"]), _stats(rows["leading"])
        out[method] = {
            "trailing": {c: st_tr[c]["mean"] for c in COMPONENTS},
            "leading": {c: st_ld[c]["mean"] for c in COMPONENTS},
            "trailing_sd": {c: st_tr[c]["sd"] for c in COMPONENTS},
            "leading_sd": {c: st_ld[c]["sd"] for c in COMPONENTS},
            "n_double_supports": len(shared_by_all),
            "per_double_support": per,
        }
    return out


#: Components that change sign under a reflection in the sagittal plane (y → −y): the
#: medio-lateral force and, as a moment is a pseudovector, the moments about x and z.
MIRRORED_COMPONENTS = (1, 3, 5)


def double_support_curves(res: TrialIDA, *, role: str = "trailing", n_points: int = 51,
                          mirror_left: bool = True) -> dict[str, list[np.ndarray]]:
    """The wrench of the ``role`` foot ("trailing" or "leading"; moments about its ankle) over
    every double support shared by all methods, resampled to ``n_points`` from 0 to 100 % of
    the double support; key ``plates`` holds the measured plate of that foot.

    With ``mirror_left`` a left foot's Fy, Mx and Mz are negated (its wrench reflected in the
    sagittal plane), so that both feet read alike: +Fy medial, and Mx, Mz of the same sense as
    on the right foot.

    Returns
    -------
    dict
        ``{"plates" | method: [array (n_points, 6) per double support]}``.
    """
    if role not in ("trailing", "leading"):
        raise ValueError(f"role must be 'trailing' or 'leading', not {role!r}")
    t = res.motion.t_s
    series = {"plates": {s: res.plate_at_ankle(s).vector for s in SIDES}}
    for method in res.sharing:
        series[method] = {s: res.foot_wrench_at_ankle(method, s).vector for s in SIDES}
    phases = [ph for ph in res.sharing[next(iter(res.sharing))].shared
              if all(ph in s.shared for s in res.sharing.values())]
    out: dict[str, list[np.ndarray]] = {k: [] for k in series}
    for ph in phases:
        side = ph.trailing if role == "trailing" else ph.leading
        tt = np.linspace(ph.start_s, ph.end_s, n_points)
        sign = np.ones(6)
        if mirror_left and side == "left":
            sign[list(MIRRORED_COMPONENTS)] = -1.0
        for key, by_side in series.items():
            x = by_side[side]
            out[key].append(sign * np.column_stack([np.interp(tt, t, x[:, i]) for i in range(6)]))
    return out


def plate_lag_scan(res: TrialIDA, lags_ms: np.ndarray) -> dict[str, np.ndarray]:
    """RMSE of G̃ against the plate sum (Fx, Fz; whole trial) when the plates are shifted by
    each lag (positive = plate sample taken later than the kinematics), to detect a timing
    offset between the analog and the marker streams. Plates are interpolated at the analog
    rate; nothing is changed in the data.

    Returns
    -------
    dict
        ``{"lag_ms", "Fx", "Fz"}`` arrays.
    """
    if res.plates is None:
        raise NoPlatesError(f"{res.trial.path}: no force plates")
    ta = res.trial.analog_time_s
    total = sum(p.force_N for p in res.trial.plates)
    g = res.ida.total.force_N
    t = res.motion.t_s
    inner = slice(10, -10)
    out = {"lag_ms": np.asarray(lags_ms, float), "Fx": [], "Fz": []}
    for lag in out["lag_ms"]:
        for i, key in ((0, "Fx"), (2, "Fz")):
            fp = np.interp(t + lag / 1000.0, ta, total[:, i])
            out[key].append(float(rmse(fp[inner], g[inner, i])))
    return {k: np.asarray(v) for k, v in out.items()}


def pig_comparison(res: TrialIDA, *, method: str = "cfp") -> dict:
    """Our sagittal hip/knee/ankle moments vs Plug-in-Gait's (conventions in :mod:`gaitlib.pig`).

    The like-for-like comparison (``"single_support"``): the stance leg over the frames of
    single support in which the stance foot is alone on its plate (:func:`clean_single_supports`); our
    torques projected on PiG's own medio-lateral axis of the distal segment; PiG's moments
    passed through our SSA filter. Two inputs to our model: ``raw_plates`` (each foot's
    measured plate, bottom-up, as PiG does) and ``cfp`` (the ``method`` sharing: in single
    support the stance foot carries the kinematics-derived G̃).

    ``ladder`` applies the fixes one at a time (both inputs), starting from the earlier
    comparison: 2 clean strides, our segment frames, PiG as stored (``"ours"`` and
    ``"bottom_up_plates"``, strides overlapping a shared plate contact left out).

    Returns
    -------
    dict
        ``{"single_support": {"raw_plates" | "cfp": {joint: {"rmse_Nm", "r", "n_frames",
        "mean_difference_Nm"}}, "n_frames", "n_phases"}, "ladder": [{"step", "input", joint: {"r",
        "rmse_Nm"}}], "single_support_series": {input: {joint: (ours, pig)}}, "ours",
        "bottom_up_plates", "n_strides", "curves"}``.
    """
    from gaitlib import pig
    from gaitlib.dynamics import joint_torques

    if res.plates is None:
        raise NoPlatesError(f"{res.trial.path}: no force plates")
    t, q = res.motion.t_s, res.motion.q
    clean = {side: [st for st in gevents.strides(res.trial.events, side)
                    if not any(a < st.end_s and b > st.start_s for a, b in res.excluded)] for side in SIDES}
    taus = {"cfp": res.torques[method],
            "raw_plates": joint_torques(res.model, res.motion, res.plates, motion_torques=res.ida.tau_tilde)}
    own = {k: pig.our_sagittal(res.model, v) for k, v in taus.items()}
    in_pig = {k: pig.sagittal_in_pig_frames(res.model, q, v, res.trial) for k, v in taus.items()}
    ref = pig.pig_sagittal(res.trial)
    ref_f = pig.filtered_like_ours(ref)
    phases = clean_single_supports(res)
    windows = {side: np.any([m for ph, m in phases if ph.stance == side], axis=0) for side in SIDES}
    ladder = []
    for step, ours, pg, win in (("2 strides, our frames, PiG as stored", own, ref, None),
                                ("single supports, our frames, PiG as stored", own, ref, windows),
                                ("single supports, PiG frames, PiG as stored", in_pig, ref, windows),
                                ("single supports, PiG frames, PiG filtered", in_pig, ref_f, windows)):
        for key in ("raw_plates", "cfp"):
            c = (pig.compare_sagittal(ours[key], pg, t, clean) if win is None
                 else pig.compare_in_windows(ours[key], pg, win))
            ladder.append({"step": step, "input": key,
                           **{j: {"r": c[j]["r"], "rmse_Nm": c[j]["rmse_Nm"]} for j in pig.PIG_SAGITTAL}})
    single = {key: pig.compare_in_windows(in_pig[key], ref_f, windows) for key in ("raw_plates", "cfp")}
    series = {key: pig.pooled_series(in_pig[key], ref_f, windows) for key in ("raw_plates", "cfp")}
    curves = {"ours": {}, "pig": {}}
    for joint in pig.PIG_SAGITTAL:
        for key, src in (("ours", own["cfp"]), ("pig", ref)):
            rows = [pig.stride_normalised(src[(joint, side)], t, clean[side]) for side in SIDES if clean[side]]
            curves[key][joint] = np.vstack(rows)
    return {"single_support": {**single, "n_frames": single["raw_plates"]["hip"]["n_frames"], "n_phases": len(phases)},
            "ladder": ladder, "single_support_series": series,
            "ours": pig.compare_sagittal(own["cfp"], ref, t, clean),
            "bottom_up_plates": pig.compare_sagittal(own["raw_plates"], ref, t, clean),
            "n_strides": sum(len(v) for v in clean.values()), "curves": curves}


def pig_knee_centre_offset_mm(res: TrialIDA) -> dict[str, float]:
    """Median distance (mm) by which Plug-in-Gait's knee joint centre (the origin of its femur
    segment) lies anterior of ours (the epicondyle midpoint of the HBM2 rules), along PiG's
    femur anterior axis, per side: a knee centre in front of ours shortens the ground
    reaction's lever arm about the knee in stance and shifts PiG's knee moment."""
    from gaitlib import pig

    out = {}
    for side in SIDES:
        ours = frame_positions(res.model, res.motion.q, f"J_knee_{side[0]}")
        out[side] = float(1000 * np.nanmedian(pig.segment_origin_anterior_offset_m(res.trial, "hip", side, ours)))
    return out


@dataclass(frozen=True)
class ResampledIDA:
    """The IDA of :func:`resample_ida` at new times: motion, G̃, foot wrenches per method
    (about the ground projection of J1, lab frame) and joint torques per method."""

    motion: Motion
    ida: IDAResult
    plates: dict[str, Wrench] | None
    sharing: dict[str, SharingResult]
    torques: dict[str, np.ndarray]


def resample_ida(res: TrialIDA, t_s: np.ndarray, *, methods: tuple[str, ...] | None = None) -> ResampledIDA:
    """Re-evaluate the chain at arbitrary times ``t_s`` (e.g. a 1 ms grid for forward
    dynamics): (q, v, a) from the splines of z, G̃ by RNEA, plates interpolated from the
    analog samples (1000 Hz here), and the same sharing and joint torques as :func:`run_ida`.
    """
    t_s = np.asarray(t_s, dtype=float)
    methods = tuple(res.sharing) if methods is None else methods
    spl = res.z_spline
    q, v, a = state_from_independent(res.model, spl.position(t_s), spl.velocity(t_s), spl.acceleration(t_s))
    motion = Motion(t_s, q, v, a)
    ida = inverse_dynamics(res.model, motion)
    plates = None
    if res.plates is not None:
        plates = foot_plate_wrenches(res.trial, res.plate_assignment, t_s, marker_rate=False)
    sharing = {m: share_trial(ida, motion, res.model, plates or {}, res.phases, method=m, excluded=res.excluded)
               for m in methods}
    torques = {m: joint_torques(res.model, motion, sh.feet, motion_torques=ida.tau_tilde) for m, sh in sharing.items()}
    return ResampledIDA(motion=motion, ida=ida, plates=plates, sharing=sharing, torques=torques)


def ida_speed_ratio(res: TrialIDA, *, repeats: int = 3, method: str | None = None,
                    clock=None) -> dict[str, float]:
    """Time the IDA step a user runs against a bare ``pinocchio.rnea`` loop over the same
    frames, same process (best of ``repeats`` each).

    Timings: the bare loop; :func:`gaitlib.dynamics.inverse_dynamics` alone (G̃ and T̃m);
    the whole step as :func:`run_ida` and ``gaitlib ida`` do it after the sharing —
    ``inverse_dynamics`` followed by :func:`gaitlib.dynamics.joint_torques` with the foot
    wrenches of ``method`` (default: the first sharing method of ``res``) and the IDA's own
    ``RNEA(q, v, a)`` passed in (``motion_torques``); the same step with ``joint_torques``'s
    defaults alone (closed form, recomputing that RNEA); and with the per-frame ``fext`` path
    (``closed_form=False``).

    Returns
    -------
    dict
        ``{"bare_rnea_s", "ida_s", "ratio", "ida_torques_s", "ida_torques_ratio",
        "ida_torques_closed_form_s", "ida_torques_closed_form_ratio", "ida_torques_per_frame_s",
        "ida_torques_per_frame_ratio"}`` (times in s of ``clock``, default the wall clock
        ``time.perf_counter``, e.g. ``time.process_time`` for CPU time on a loaded machine,
        and their ratios to the bare loop; for benchmarks, not tests).
    """
    import time

    clock = time.perf_counter if clock is None else clock

    m, mo = res.model, res.motion
    feet = res.sharing[method or next(iter(res.sharing))].feet
    d = m.createData()

    def bare() -> None:
        for k in range(len(mo.t_s)):
            pin.rnea(m, d, mo.q[k], mo.v[k], mo.a[k])

    def ours() -> None:
        inverse_dynamics(m, mo)

    def step() -> None:  # what run_ida does
        ida = inverse_dynamics(m, mo)
        joint_torques(m, mo, feet, motion_torques=ida.tau_tilde)

    def step_closed_form() -> None:
        inverse_dynamics(m, mo)
        joint_torques(m, mo, feet)

    def step_per_frame() -> None:
        inverse_dynamics(m, mo)
        joint_torques(m, mo, feet, closed_form=False)

    best = {}
    for name, fn in (("bare_rnea_s", bare), ("ida_s", ours), ("ida_torques_s", step),
                     ("ida_torques_closed_form_s", step_closed_form), ("ida_torques_per_frame_s", step_per_frame)):
        times = []
        for _ in range(repeats):
            t0 = clock()
            fn()
            times.append(clock() - t0)
        best[name] = min(times)
    best["ratio"] = best["ida_s"] / best["bare_rnea_s"]
    for key in ("ida_torques", "ida_torques_closed_form", "ida_torques_per_frame"):
        best[f"{key}_ratio"] = best[f"{key}_s"] / best["bare_rnea_s"]
    return best


#: Sign making each sagittal moment of :func:`gaitlib.pig.our_sagittal` extensor (hip, knee) /
#: plantarflexor (ankle) positive.
EXTENSOR_SIGN = {"hip": 1.0, "knee": -1.0, "ankle": 1.0}
STRIDE_CSV_COLUMNS = ("side", "stride", "pct_stride", "Fx_pctBW", "Fy_pctBW", "Fz_pctBW",
                      "hip_Nm_per_kg", "knee_Nm_per_kg", "ankle_Nm_per_kg",
                      "hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg")


def stride_curves(res: TrialIDA, *, method: str = "cfp", n_points: int = 101) -> list[dict]:
    """Per-stride, time-normalised curves of each leg (foot strike to next foot strike of the
    same foot, ``n_points`` from 0 to 100 %): the foot's ground reaction from ``method`` in %
    body weight (lab axes: X forward, Y left, Z up; not mirrored), the sagittal hip, knee and
    ankle moments in N·m/kg, extensor / plantarflexor positive, and the sagittal joint angles in
    degrees (hip and knee flexion, ankle dorsiflexion positive; :func:`gaitlib.angles.sagittal_angles_deg`
    on the consistent motion, defined on every stride). Every stride of the trial's
    events is kept; where the method is undefined (a double support it skipped because a plate
    carried both feet) the values are NaN.

    Returns
    -------
    list of dict
        One row per (side, stride, point), keys :data:`STRIDE_CSV_COLUMNS`.
    """
    from gaitlib.angles import sagittal_angles_deg
    from gaitlib.pig import our_sagittal, stride_normalised

    mass = res.trial.subject.require_mass()
    t = res.motion.t_s
    moments = our_sagittal(res.model, res.torques[method])
    rows = []
    for side in ("left", "right"):
        force = res.foot_wrench_at_ankle(method, side).force_N * (100.0 / (mass * 9.81))
        cols = [stride_normalised(force[:, k], t, gevents.strides(res.trial.events, side), n_points=n_points)
                for k in range(3)]
        cols += [stride_normalised(EXTENSOR_SIGN[j] * moments[(j, side)] / mass, t,
                                   gevents.strides(res.trial.events, side), n_points=n_points)
                 for j in ("hip", "knee", "ankle")]
        angles = sagittal_angles_deg(res.model, res.motion.q, side)
        cols += [stride_normalised(angles[j], t, gevents.strides(res.trial.events, side), n_points=n_points)
                 for j in ("hip", "knee", "ankle")]
        per = np.stack(cols, axis=-1)  # (n_strides, n_points, 9)
        pct = np.linspace(0.0, 100.0, n_points)
        for k, stride in enumerate(per):
            rows += [dict(zip(STRIDE_CSV_COLUMNS, (side, k + 1, p, *v))) for p, v in zip(pct, stride)]
    return rows


def write_stride_csv(rows: list[dict], path) -> None:
    """Write :func:`stride_curves` rows as CSV (6 significant digits, so rebuilding is exact)."""
    from pathlib import Path

    lines = [",".join(STRIDE_CSV_COLUMNS)]
    for r in rows:
        lines.append(",".join(str(r[c]) if c in ("side", "stride") else f"{r[c]:.6g}" for c in STRIDE_CSV_COLUMNS))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
