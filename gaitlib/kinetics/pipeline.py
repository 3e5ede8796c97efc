"""The whole inverse-dynamics chain of Chapter 4 on one C3D trial: :func:`run_ida`.

Its body is the chain, one call per stage into the stage's package:

=========================  ==================================================================
stage                      call
=========================  ==================================================================
input checks               :func:`~gaitlib.kinetics.plates.check_plates_for`,
                           :func:`~gaitlib.motion.events.require_events`,
                           :func:`~gaitlib.io.checks.check_subject`
protocol                   :func:`~gaitlib.protocols.protocol.resolve_protocol` (+ builder option)
plates → feet              :func:`~gaitlib.kinetics.plates.assign_plates`
marker targets             :func:`~gaitlib.motion.markers.joint_targets` (filter, rules)
subject model              :func:`~gaitlib.body.subject.fit_subject_model`
kinematic consistency      :func:`~gaitlib.motion.consistency.solve_consistency`
z → splines → (q, v, a)    :func:`~gaitlib.motion.coordinates.smooth_motion`
RNEA (G̃)                   :func:`~gaitlib.kinetics.inverse_dynamics.inverse_dynamics`
support phases             :func:`~gaitlib.motion.events.support_phases_of`
measured foot wrenches     :func:`~gaitlib.kinetics.plates.measured_feet`
sharing (CFP / CFP1 / STA) :func:`~gaitlib.kinetics.sharing.share_methods`
STA's COPs in the feet     :func:`foot_supports`, :func:`~gaitlib.kinetics.sharing.clamp_to_support`
                           (``support_clamp``; not in the thesis)
joint torques              :func:`~gaitlib.kinetics.inverse_dynamics.torques_per_method`
=========================  ==================================================================

:class:`TrialIDA` keeps every intermediate result so the chapters and the CLI use the same
numbers; :func:`resample_ida` re-evaluates the chain at other times (forward dynamics).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import pinocchio as pin

from gaitlib.body.subject import SubjectModel, fit_subject_model, thesis_measurements
from gaitlib.io.checks import check_lateral_medial, check_segment_lengths, check_subject
from gaitlib.io.trial import Trial
from gaitlib.kinetics.inverse_dynamics import (
    ANKLE_FRAME,
    IDAResult,
    frame_positions,
    inverse_dynamics,
    joint_torques,
    torques_per_method,
)
from gaitlib.kinetics.plates import (
    SIDES,
    NoPlatesError,
    assign_plates,
    check_plates_for,
    foot_plate_wrenches,
    measured_feet,
)
from gaitlib.kinetics.sharing import (
    DERIVED_METHODS,
    FootSupport,
    SharingResult,
    clamp_to_support,
    foot_support,
    share_methods,
    share_trial,
)
from gaitlib.kinetics.wrench import Wrench
from gaitlib.motion.consistency import ConsistencyResult, solve_consistency
from gaitlib.motion.coordinates import Motion, smooth_motion, state_from_independent
from gaitlib.motion.events import Phase, require_events, support_phases_of
from gaitlib.motion.markers import joint_targets
from gaitlib.motion.signal import SplineTrajectory
from gaitlib.protocols.protocol import Protocol, ResolvedProtocol, resolve_protocol, with_model_builder
from gaitlib.protocols.targets import Targets, thigh_shank_lengths

__all__ = [
    "add_sharing",
    "foot_supports",
    "resample_ida",
    "TrialIDA",
    "run_ida",
]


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
    #: The feet's support areas at ``motion.t_s`` when the STA feet were clamped to them
    #: (``run_ida(support_clamp=True)``), else None.
    support: dict[str, FootSupport] | None = None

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
    support_clamp: bool = True,
) -> TrialIDA:
    """Run the Chapter 4 chain on a trial of any shipped (or given) protocol.

    Parameters
    ----------
    trial : Trial
    protocol : str or Protocol, optional
        ``"hbm2"``, ``"thesis37"``, ``"pig_lower"``, ``"pig_full"``, a TOML path, or
        ``None``/``"auto"``: detected from the labels (:func:`gaitlib.protocols.protocol.detect_protocol`).
    bsp : str
        Body-segment parameters (:mod:`gaitlib.body.subject`): ``"de_leva"`` (default),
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
    support_clamp : bool
        Keep the centre of pressure of each foot of the STA methods (:data:`DERIVED_METHODS`,
        whose foot wrenches are derived from G̃, in double and single support) inside the
        foot's support area (:func:`foot_supports`, :func:`~gaitlib.kinetics.sharing.clamp_to_support`);
        the moved feet no longer add up to G̃ exactly (:meth:`SharingResult.residual`, the root
        entries of the torques). Default True; the thesis's STA (Eq. 4.12–4.13) has no such
        clamp: ``False`` reproduces it. CFP and CFP1 are never clamped.
    """
    has_plates = check_plates_for(trial, methods)                       # kinetics: CFP needs loaded plates
    require_events(trial)                                                 # motion: events stored or detected
    check_subject(trial, mass_kg=mass_kg, height_m=height_m)              # io: mass, height, plate weight
    resolved = resolve_protocol(trial, protocol)                          # protocols: labels → protocol
    check_lateral_medial(trial, resolved)                                 # io: left/right markers not swapped
    assignment = assign_plates(trial, methods) if has_plates else None    # kinetics: plate → foot, per contact
    resolved = with_model_builder(resolved, model)                        # protocols: model builder option
    targets, centres = joint_targets(trial, protocol=resolved, filter=filter, ssa=ssa, params=params,
                                     mass_kg=mass_kg, height_m=height_m)   # motion: filter, joint centres, axes
    check_segment_lengths(thigh_shank_lengths(targets), path=trial.path)  # io: unit slips, swapped markers
    subject = fit_subject_model(trial, targets, centres, protocol=resolved, bsp=bsp, mass_kg=mass_kg,
                                height_m=height_m, measurements=thesis_measurements(params))  # body
    cons = solve_consistency(subject.model, targets, subject.targets)     # motion: consistent q per frame
    spline, motion = smooth_motion(subject.model, trial.time_s, cons.q, filter=filter, ssa=ssa,
                                   spline_rmse_tolerance=spline_rmse_tolerance)  # motion: z → splines → q, v, a
    ida = inverse_dynamics(subject.model, motion)                         # kinetics: G̃ (RNEA)
    phases = support_phases_of(trial, plate_timed=has_plates)             # motion: single / double supports
    feet = measured_feet(trial, assignment, motion.t_s, plate_lag_s=plate_lag_s)  # kinetics: plates per foot
    sharing = share_methods(ida, motion, subject.model, feet.wrenches or {}, phases, methods=methods,
                            excluded=feet.excluded)                       # kinetics: CFP / CFP1 / STA
    support = _supports_for(trial, resolved, motion.t_s, height_m, methods) if support_clamp else None
    sharing = _clamped(sharing, support)                                  # kinetics: STA's COPs in the feet
    torques = torques_per_method(subject.model, motion, sharing, ida,
                                 unmeasured=cons.undetermined_frames)     # kinetics: joint torques
    return TrialIDA(trial=trial, targets=targets, subject=subject, consistency=cons, z_spline=spline,
                    motion=motion, ida=ida, plates=feet.wrenches, phases=phases, excluded=feet.excluded,
                    sharing=sharing, torques=torques, plate_of_side=feet.plate_of_side, protocol=resolved,
                    plate_assignment=assignment, support=support)


def foot_supports(trial: Trial, protocol: ResolvedProtocol, t_s: np.ndarray, *,
                  height_m: float | None = None) -> dict[str, FootSupport]:
    """Each foot's support area at the times ``t_s`` (s): the heel–toe segment of the protocol's
    heel and toe markers (``protocol.feet``; marker gaps filled by linear interpolation in time)
    widened by half the foot breadth for the body height (:func:`~gaitlib.kinetics.sharing.foot_support`).

    Parameters
    ----------
    trial : Trial
    protocol : ResolvedProtocol
    t_s : ndarray, shape (n,)
    height_m : float, optional
        Overrides the file's subject height.

    Returns
    -------
    dict
        ``{"left": FootSupport, "right": FootSupport}``, each (n, 3) markers.

    Raises
    ------
    ValueError
        A foot's heel or toe marker is not in the file, or never seen.
    """
    height = trial.subject.require_height() if height_m is None else float(height_m)
    t_s = np.asarray(t_s, dtype=float)
    out = {}
    for side in SIDES:
        if side not in protocol.feet:
            raise ValueError(f"{trial.path}: protocol {protocol.protocol.name!r} has no heel/toe markers of the {side} "
                             "foot in the file, so its support area is unknown; run_ida(support_clamp=False) skips it")
        markers = []
        for label in protocol.feet[side]:
            x = trial.marker(label)
            ok = np.isfinite(x).all(axis=1)
            if not ok.any():
                raise ValueError(f"{trial.path}: marker {label} of the {side} foot is never seen; "
                                 "run_ida(support_clamp=False) skips the support clamp")
            markers.append(np.column_stack([np.interp(t_s, trial.time_s[ok], x[ok, k]) for k in range(3)]))
        out[side] = foot_support(markers[0], markers[1], height)
    return out


def _supports_for(trial: Trial, protocol: ResolvedProtocol, t_s: np.ndarray, height_m: float | None,
                  methods: tuple[str, ...]) -> dict[str, FootSupport] | None:
    """:func:`foot_supports`, or None when they cannot be built and no STA method needs them."""
    try:
        return foot_supports(trial, protocol, t_s, height_m=height_m)
    except ValueError:
        if any(m in DERIVED_METHODS for m in methods):
            raise
        return None


def _clamped(sharing: dict[str, SharingResult], support: dict[str, FootSupport] | None) -> dict[str, SharingResult]:
    """The STA results of ``sharing`` clamped to ``support`` (None: all unchanged)."""
    if support is None:
        return sharing
    return {m: clamp_to_support(sh, support) if m in DERIVED_METHODS else sh for m, sh in sharing.items()}


def add_sharing(res: TrialIDA, method: str) -> TrialIDA:
    """``res`` with one more sharing method (and its joint torques), e.g. ``"sta_as_printed"``,
    computed on the same motion, plates, phases and exclusions as :func:`run_ida` (and clamped
    to the feet's support as it was, ``res.support``)."""
    sh = share_trial(res.ida, res.motion, res.model, res.plates or {}, res.phases, method=method, excluded=res.excluded)
    sh = _clamped({method: sh}, res.support)[method]
    return replace(res, sharing={**res.sharing, method: sh},
                   torques={**res.torques, method: joint_torques(res.model, res.motion, sh.feet,
                                                                 motion_torques=res.ida.tau_tilde)})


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
    analog samples (1000 Hz here), and the same sharing (with the same support clamp, the
    feet's markers interpolated) and joint torques as :func:`run_ida`.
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
    support = None if res.support is None else {s: sup.interpolated(res.motion.t_s, t_s) for s, sup in res.support.items()}
    sharing = _clamped(sharing, support)
    torques = {m: joint_torques(res.model, motion, sh.feet, motion_torques=ida.tau_tilde) for m, sh in sharing.items()}
    return ResampledIDA(motion=motion, ida=ida, plates=plates, sharing=sharing, torques=torques)


