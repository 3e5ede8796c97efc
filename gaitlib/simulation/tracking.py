"""Forward dynamics driven by the inverse dynamics: the experiment of thesis Section 4.7.

Orchestration only: the integrators and the PD law live in :mod:`gaitlib.simulation.fdyn`; the IDA
chain in :mod:`gaitlib.kinetics.pipeline`.  Conventions (axes, units, ground reaction on the subject)
are those of :mod:`gaitlib`.

The circle
    The IDA of a trial gives, for one sharing method, joint torques ``τ`` (nv,) and one
    wrench per foot.  Fed back into the equations of motion from the measured initial state
    they should reproduce the measured motion.  :func:`driving_inputs` collects them on the
    integration grid (re-evaluated there from the splines by
    :func:`gaitlib.kinetics.pipeline.resample_ida`), :func:`simulate_window` integrates one window
    open loop or with the thesis's PD controller (Eqs. (4.14)–(4.16)) and measures how the
    simulation departs from the measurement.
Foot wrenches
    Each foot receives its wrench as a force (lab axes) and a moment about the *measured*
    ankle-joint centre, applied at the ankle joint of the simulated foot
    (:class:`AnkleWrenchForces`).  Moving a wrench about the measured ankle is the same as
    applying its force at the measured centre of pressure, so the simulated foot sees the
    measured force line for as long as its ankle stays where it was measured.  The lab
    direction of force and moment is kept (they are rotated into the simulated foot's
    joint frame at every evaluation).
Root
    The root entries of ``τ`` (the wrench still missing at the pelvis: ≈ 0 for CFP and STA,
    the plates' residual for the conventional bottom-up IDA) are **not** applied; they are
    kept in :attr:`DrivingInputs.root_residual` for the record, as the thesis drives the
    model only through the feet.
Pelvis-driven variant
    ``"pelvis_driven"`` applies instead the full, unshared IDA generalized forces: the total
    wrench G̃ on the pelvis (lab axes, about the measured lumbar joint, applied at the
    simulated one: :attr:`DrivingInputs.root_wrench`) and the joint torques T̃m that go with
    a pelvis-supported body (``IDAResult.tau_tilde``), no foot wrenches. This is what
    actuators on the thesis's absolute coordinates (lumbar position and absolute segment
    angles, Sections 3.4 and 4.7) amount to. The difference from the foot-driven runs: a
    wrench applied at a foot moves with that simulated foot, so once a foot drifts its
    ground reaction acts at the wrong place and feeds the drift; the pelvis wrench acts on
    the heaviest body and is not carried away by the legs' errors.
Methods
    ``"cfp"``, ``"cfp1"``, ``"sta"`` — the sharings of :func:`gaitlib.kinetics.pipeline.run_ida`;
    ``"raw_plates"`` — each foot gets its own force plate and the joint torques are computed
    with those plates (bottom-up IDA, not dynamically consistent with the motion).
Errors
    :func:`flexion_angles` (flexion–extension of ankle, knee and hip of both legs, the
    analogue of thesis Fig. 4.16), pelvis (root) position, and the full tangent error
    ``pin.difference(q_sim, q_meas)``; :func:`time_to_threshold` gives when an error first
    exceeds a bound.

References
----------
Thesis, Section 4.7 (Figs. 4.16–4.20, Eqs. (4.14)–(4.16)); Sections 3.5.3–3.5.4.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from gaitlib.motion import events as gevents
from gaitlib.simulation import fdyn
from gaitlib.kinetics.inverse_dynamics import ANKLE_FRAME, FOOT_JOINT, IDAResult, frame_positions, joint_torques
from gaitlib.motion.coordinates import Motion
from gaitlib.kinetics.pipeline import ResampledIDA, TrialIDA, resample_ida
from gaitlib.kinetics.wrench import Wrench

__all__ = [
    "FLEXION_JOINTS",
    "METHODS",
    "SimulationInputError",
    "AnkleWrenchForces",
    "build_problem",
    "open_loop_growth_rate",
    "open_loop_times",
    "pd_summary",
    "pelvis_driven_inputs",
    "extended_window",
    "run_pelvis_driven",
    "run_study",
    "window_inputs",
    "DrivingInputs",
    "GridSeries",
    "StrideWindow",
    "WindowRun",
    "driving_inputs",
    "flexion_angles",
    "inputs_from_wrenches",
    "measured_reference",
    "simulate",
    "simulate_window",
    "stride_windows",
    "time_to_threshold",
]

F64 = NDArray[np.float64]
SIDES = ("left", "right")
METHODS = ("cfp", "cfp1", "sta", "sta_as_printed", "raw_plates", "pelvis_driven")
#: Methods that need no sharing of :func:`gaitlib.kinetics.pipeline.resample_ida`.
_UNSHARED = ("raw_plates", "pelvis_driven")

#: The six flexion angles of thesis Fig. 4.16: (label, joint name, sign).  Each is the rotation
#: of the distal segment relative to the proximal one about the proximal segment's
#: mediolateral (y) axis, first angle of a Y–X–Z sequence; the sign makes hip and knee
#: flexion and ankle dorsiflexion positive.
FLEXION_JOINTS: tuple[tuple[str, str, float], ...] = (
    ("ankle_l", "ankle_l", -1.0),
    ("knee_l", "knee_l", 1.0),
    ("hip_l", "hip_l", -1.0),
    ("ankle_r", "ankle_r", -1.0),
    ("knee_r", "knee_r", 1.0),
    ("hip_r", "hip_r", -1.0),
)


class SimulationInputError(ValueError):
    """A window, method or input series that cannot be simulated (names the culprit)."""


# --------------------------------------------------------------------------- time series
class GridSeries:
    """Values on a time grid, read at any instant by linear interpolation.

    Parameters
    ----------
    t_s : ndarray, shape (n,)
        Strictly increasing instants [s].
    values : ndarray, shape (n, m)
        Samples; an instant on the grid returns its sample exactly.
    """

    def __init__(self, t_s: F64, values: F64) -> None:
        self.t_s = np.asarray(t_s, dtype=float)
        self.values = np.asarray(values, dtype=float)
        if self.values.shape[0] != self.t_s.size:
            raise SimulationInputError(f"GridSeries: {self.values.shape[0]} samples for {self.t_s.size} instants")
        self._h = float(np.median(np.diff(self.t_s))) if self.t_s.size > 1 else 1.0

    def index(self, t_s: float) -> tuple[int, float]:
        """``(k, w)`` with ``t = (1 − w)·t_k + w·t_{k+1}``, clamped to the grid."""
        t = self.t_s
        k = int(round((t_s - t[0]) / self._h))
        if 0 <= k < t.size and abs(t[k] - t_s) <= 1e-9:
            return k, 0.0
        k = int(np.clip(np.searchsorted(t, t_s) - 1, 0, t.size - 2))
        w = float(np.clip((t_s - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0))
        return k, w

    def __call__(self, t_s: float) -> F64:
        k, w = self.index(t_s)
        if w == 0.0:
            return self.values[k]
        return (1.0 - w) * self.values[k] + w * self.values[k + 1]


# ------------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class DrivingInputs:
    """What drives one forward-dynamics run, sampled on the integration grid.

    Attributes
    ----------
    method : str
        ``"cfp"``, ``"cfp1"``, ``"sta"``, ``"raw_plates"`` or a label of the caller's.
    measured : Motion
        The measured motion (q, v, a) on the grid: initial state and PD reference.
    torque : ndarray, shape (n, nv)
        Joint torques applied [N·m]; root entries zero.
    root_residual : ndarray, shape (n, 6)
        The root entries of the IDA torques that are *not* applied (pelvis frame) [N, N·m].
    ankle_force_N, ankle_moment_Nm : dict
        Per side, (n, 3) lab-frame force and moment about the measured ankle-joint centre.
    root_wrench : ndarray, shape (n, 6), optional
        Lab-frame force and moment about the measured root (lumbar) origin applied at the
        simulated root (``"pelvis_driven"``); ``None``: nothing on the pelvis.
    """

    method: str
    measured: Motion
    torque: F64
    root_residual: F64
    ankle_force_N: dict[str, F64]
    ankle_moment_Nm: dict[str, F64]
    root_wrench: F64 | None = None

    @property
    def t_s(self) -> F64:
        return self.measured.t_s

    @property
    def defined(self) -> bool:
        """``True`` when every input is finite on the whole grid."""
        arrs = [self.torque, *self.ankle_force_N.values(), *self.ankle_moment_Nm.values()]
        if self.root_wrench is not None:
            arrs.append(self.root_wrench)
        return bool(all(np.isfinite(a).all() for a in arrs))


def inputs_from_wrenches(
    model: pin.Model,
    motion: Motion,
    foot_wrenches: dict[str, Wrench],
    *,
    method: str,
    torques: F64 | None = None,
) -> DrivingInputs:
    """Driving inputs from a motion and one wrench per foot (any moment point).

    Parameters
    ----------
    model : pin.Model
        Free-flyer model with the ankle joints and frames of :mod:`gaitlib.kinetics.inverse_dynamics`.
    motion : Motion
        On the integration grid.
    foot_wrenches : dict
        ``{"left": Wrench, "right": Wrench}`` (n, 3), lab frame, on the subject.
    method : str
        Label.
    torques : ndarray, shape (n, nv), optional
        The IDA torques for these wrenches if already computed
        (:func:`gaitlib.kinetics.inverse_dynamics.joint_torques` otherwise).

    Returns
    -------
    DrivingInputs
    """
    tau = joint_torques(model, motion, foot_wrenches) if torques is None else np.array(torques, dtype=float)
    if tau.shape != (motion.t_s.size, model.nv):
        raise SimulationInputError(f"torques for {method!r}: shape {tau.shape}, expected {(motion.t_s.size, model.nv)}")
    root = tau[:, :6].copy()
    tau[:, :6] = 0.0
    force, moment = {}, {}
    for side in SIDES:
        w = foot_wrenches[side].at(frame_positions(model, motion.q, ANKLE_FRAME[side]))
        force[side], moment[side] = np.asarray(w.force_N, float), np.asarray(w.moment_Nm, float)
    return DrivingInputs(method, motion, tau, root, force, moment)


def pelvis_driven_inputs(motion: Motion, ida: IDAResult) -> DrivingInputs:
    """The unshared IDA as inputs: G̃ on the pelvis and the pelvis-supported joint torques.

    Parameters
    ----------
    motion : Motion
        On the integration grid.
    ida : IDAResult
        :func:`gaitlib.kinetics.inverse_dynamics.inverse_dynamics` of ``motion``: ``total`` (lab force and
        moment about the lumbar joint = root origin) and ``tau_tilde`` (n, nv).

    Returns
    -------
    DrivingInputs
        ``root_wrench`` = G̃, ``torque`` = T̃m (root entries zero), feet unloaded,
        ``root_residual`` zero: on the measured motion these inputs reproduce its
        accelerations exactly (Eq. 4.6).
    """
    n = motion.t_s.size
    tau = np.array(ida.tau_tilde, dtype=float)
    tau[:, :6] = 0.0
    zero = {s: np.zeros((n, 3)) for s in SIDES}
    wrench = np.hstack([ida.total.force_N, ida.total.moment_Nm])
    return DrivingInputs("pelvis_driven", motion, tau, np.zeros((n, 6)), zero, {s: z.copy() for s, z in zero.items()},
                         root_wrench=wrench)


def driving_inputs(res: TrialIDA, t_s: F64, *, method: str, resampled: ResampledIDA | None = None) -> DrivingInputs:
    """The IDA of a trial re-evaluated on the grid ``t_s`` as forward-dynamics inputs.

    Parameters
    ----------
    res : TrialIDA
    t_s : ndarray, shape (n,)
        Integration grid [s] (e.g. a stride at 1 ms).
    method : {"cfp", "cfp1", "sta", "sta_as_printed", "raw_plates", "pelvis_driven"}
        Sharing whose foot wrenches and joint torques drive the model; ``"raw_plates"``: the
        plates on the feet and the bottom-up joint torques computed with them;
        ``"pelvis_driven"``: :func:`pelvis_driven_inputs`.
    resampled : ResampledIDA, optional
        :func:`gaitlib.kinetics.pipeline.resample_ida` on ``t_s`` already computed (with ``method``
        among its sharings for a sharing method).

    Returns
    -------
    DrivingInputs
    """
    if method not in METHODS:
        raise SimulationInputError(f"unknown method {method!r}; use one of {METHODS}")
    t_s = np.asarray(t_s, dtype=float)
    if resampled is None:
        resampled = resample_ida(res, t_s, methods=() if method in _UNSHARED else (method,))
    if resampled.motion.t_s.shape != t_s.shape or np.abs(resampled.motion.t_s - t_s).max() > 1e-12:
        raise SimulationInputError("resampled IDA is not on the requested grid")
    if method == "pelvis_driven":
        return pelvis_driven_inputs(resampled.motion, resampled.ida)
    if method == "raw_plates":
        if resampled.plates is None:
            raise SimulationInputError(f"{res.trial.path}: no force plates, 'raw_plates' impossible")
        return inputs_from_wrenches(res.model, resampled.motion, resampled.plates, method=method)
    if method not in resampled.sharing:
        raise SimulationInputError(f"resampled IDA has no sharing {method!r} (has {tuple(resampled.sharing)})")
    return inputs_from_wrenches(res.model, resampled.motion, resampled.sharing[method].feet, method=method,
                                torques=resampled.torques[method])


class AnkleWrenchForces:
    """External forces of :class:`gaitlib.simulation.fdyn.ForwardDynamicsProblem`: each foot's wrench
    (lab axes, moment about the measured ankle) applied at the simulated ankle joint, and,
    with ``joint_moments="lab"``, the joint torques as lab-fixed couples.

    ``__call__(t, q, v)`` returns ``njoints`` ``pin.Force`` in joint-local frames:
    ``f_local = Rᵀ f``, ``m_local = Rᵀ m`` at each ankle joint (``R`` its simulated
    orientation).  With ``joint_moments="lab"`` each spherical joint's torque, turned into a
    lab vector ``M = R_meas τ`` with the *measured* orientation of its distal body, is applied
    as the couple ``+M`` on the distal and ``−M`` on the proximal body: on the measured motion
    this is exactly the generalized torque ``τ`` (and nothing on the other joints), but it
    keeps its lab direction when the simulated segment rotates away, as the thesis's torques
    on absolute segment angles do.  No ``derivatives``: the tangent matrix neglects the
    dependence through the simulated orientations (Newton converges, a little slower).

    Parameters
    ----------
    model : pin.Model
    inputs : DrivingInputs
    joint_moments : {"joint", "lab"}
        ``"joint"``: the joint torques are not applied here (pass ``inputs.torque`` as the
        problem's ``torque``; they then stay fixed in the distal joint frame).
    """

    def __init__(self, model: pin.Model, inputs: DrivingInputs, *, joint_moments: str = "joint") -> None:
        if joint_moments not in ("joint", "lab"):
            raise SimulationInputError(f"joint_moments={joint_moments!r}: use 'joint' or 'lab'")
        self.model = model
        self.data = model.createData()
        self.jids = {s: model.getJointId(FOOT_JOINT[s]) for s in SIDES}
        t = inputs.t_s
        self.series = {s: GridSeries(t, np.hstack([inputs.ankle_force_N[s], inputs.ankle_moment_Nm[s]]))
                       for s in SIDES}  # fmt: skip
        self.root = None if inputs.root_wrench is None else GridSeries(t, inputs.root_wrench)
        self.couples: list[tuple[int, int, GridSeries]] = []
        if joint_moments == "lab":
            data = model.createData()
            for j in range(2, model.njoints):
                if model.joints[j].nv != 3:
                    raise SimulationInputError(f"joint_moments='lab' needs spherical joints; "
                                               f"{model.names[j]!r} has nv = {model.joints[j].nv}")
            lab = np.zeros((t.size, model.njoints, 3))
            for k, qk in enumerate(inputs.measured.q):
                pin.forwardKinematics(model, data, qk)
                for j in range(2, model.njoints):
                    iv = model.joints[j].idx_v
                    lab[k, j] = data.oMi[j].rotation @ inputs.torque[k, iv : iv + 3]
            self.couples = [(j, model.parents[j], GridSeries(t, lab[:, j])) for j in range(2, model.njoints)]
        self._forces = [pin.Force.Zero() for _ in range(model.njoints)]

    def __call__(self, t_s: float, q: F64, v: F64) -> list[pin.Force]:
        pin.forwardKinematics(self.model, self.data, q)
        out = self._forces
        oMi = self.data.oMi
        zero = np.zeros(3)
        for j in range(self.model.njoints):
            out[j] = pin.Force.Zero()
        for side, j in self.jids.items():
            w = self.series[side](t_s)
            R = oMi[j].rotation
            out[j] = pin.Force(R.T @ w[:3], R.T @ w[3:])
        if self.root is not None:
            w = self.root(t_s)
            R = oMi[1].rotation
            out[1] += pin.Force(R.T @ w[:3], R.T @ w[3:])
        for j, parent, series in self.couples:
            m = series(t_s)
            out[j] += pin.Force(zero, oMi[j].rotation.T @ m)
            out[parent] -= pin.Force(zero, oMi[parent].rotation.T @ m)
        return out


def measured_reference(model: pin.Model, measured: Motion) -> fdyn.Reference:
    """``reference(t) -> (q_ref, v_ref)`` from the measured motion on its grid (geodesic
    interpolation between samples), the PD's ``z^ref`` of Eq. (4.14)."""
    times = GridSeries(measured.t_s, measured.v)

    def reference(t_s: float) -> tuple[F64, F64]:
        k, w = times.index(t_s)
        if w == 0.0:
            return measured.q[k], measured.v[k]
        return pin.interpolate(model, measured.q[k], measured.q[k + 1], w), times(t_s)

    return reference


# ---------------------------------------------------------------------------- windows
@dataclass(frozen=True)
class StrideWindow:
    """A stride (foot strike → next foot strike of the same foot) to simulate; times rounded
    to the millisecond [s]."""

    side: str
    start_s: float
    end_s: float

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def grid(self, step_s: float) -> F64:
        """Step boundaries from the start to the end (the last ≤ ``end_s``) [s]."""
        n = int(math.floor(self.duration_s / step_s + 1e-9))
        return self.start_s + step_s * np.arange(n + 1)


def stride_windows(
    res: TrialIDA,
    *,
    method: str = "cfp",
    sides: Sequence[str] = SIDES,
    check_step_s: float = 1e-3,
    end_tolerance_s: float = 0.005,
) -> list[StrideWindow]:
    """The strides over which ``method``'s sharing is defined everywhere.

    Strides run from a foot strike to the next foot strike of the same foot, taken from the
    support phases of the IDA (``res.phases``: a double support starts at the strike of its
    leading foot), so that they match the instants where the sharing switches.  A stride is
    kept if the method's foot wrenches, resampled at ``check_step_s``, are finite on the
    whole stride (double supports where one plate carries both feet, ``res.excluded``, make
    CFP undefined; ``"raw_plates"`` is checked against ``res.excluded`` directly).  A stride
    whose next double support is undefined loses its last instants (at most
    ``end_tolerance_s``): the window then ends at its last defined sample.

    Returns
    -------
    list of StrideWindow
        Sorted by start time.
    """
    out = []
    for side in sides:
        strikes = [ph.start_s for ph in res.phases if ph.kind == "double" and ph.leading == side]
        for a, b in zip(strikes[:-1], strikes[1:]):
            w = StrideWindow(side, round(a, 3), round(b, 3))
            if method == "raw_plates":
                ok = not any(x < w.end_s - end_tolerance_s and y > w.start_s for x, y in res.excluded)
            else:
                t = w.grid(check_step_s)
                rs = resample_ida(res, t, methods=(method,))
                good = np.all([np.isfinite(rs.sharing[method].feet[s].vector).all(axis=1) for s in SIDES], axis=0)
                bad = t[~good]
                ok = bad.size == 0 or (bad.min() >= w.end_s - end_tolerance_s and good[0])
                if ok and bad.size:
                    w = StrideWindow(side, w.start_s, round(float(t[good][-1]), 3))
            if ok:
                out.append(w)
    return sorted(out, key=lambda w: w.start_s)


def extended_window(window: StrideWindow, n_strides: float, end_limit_s: float) -> StrideWindow:
    """``window`` lengthened to ``n_strides`` of its own duration, ending no later than
    ``end_limit_s`` (for inputs that are defined beyond the stride, e.g. ``"pelvis_driven"``)."""
    end = min(window.start_s + n_strides * window.duration_s, end_limit_s)
    return StrideWindow(window.side, window.start_s, round(end, 3))


# ------------------------------------------------------------------------------ errors
def flexion_angles(model: pin.Model, q: F64) -> F64:
    """Flexion angles of :data:`FLEXION_JOINTS` over a configuration history [rad].

    Parameters
    ----------
    q : ndarray, shape (n, nq)

    Returns
    -------
    ndarray, shape (n, 6)
        Columns in the order of :data:`FLEXION_JOINTS`.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = np.empty((q.shape[0], len(FLEXION_JOINTS)))
    for c, (_, joint, sign) in enumerate(FLEXION_JOINTS):
        i = model.joints[model.getJointId(joint)].idx_q
        x, y, z, w = q[:, i], q[:, i + 1], q[:, i + 2], q[:, i + 3]
        r02 = 2.0 * (x * z + w * y)
        r22 = 1.0 - 2.0 * (x * x + y * y)
        out[:, c] = sign * np.arctan2(r02, r22)  # R = Ry(θ)·Rx·Rz: θ = atan2(R02, R22)
    return out


def time_to_threshold(t_s: F64, error: F64, threshold: float) -> float:
    """Time from ``t_s[0]`` to the first sample where ``error > threshold`` [s].

    Returns ``inf`` if the error never exceeds the threshold on the series (the run lasted
    at least ``t_s[-1] − t_s[0]``).

    Examples
    --------
    >>> time_to_threshold(np.array([0.0, 0.1, 0.2, 0.3]), np.array([0.0, 0.5, 1.5, 0.2]), 1.0)
    0.2
    """
    t = np.asarray(t_s, dtype=float)
    e = np.asarray(error, dtype=float)
    if t.shape != e.shape:
        raise SimulationInputError(f"time_to_threshold: t_s {t.shape} and error {e.shape} differ")
    above = np.flatnonzero(~(e <= threshold))  # NaN counts as exceeded
    return math.inf if above.size == 0 else float(t[above[0]] - t[0])


# -------------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class WindowRun:
    """One simulated window beside the measurement, on the integration grid.

    Attributes
    ----------
    method : str
    step_s : float
    controlled : bool
        With the PD controller (Eqs. (4.14)–(4.16)).
    trajectory : fdyn.Trajectory
        Possibly shorter than the window (stopped or failed; see ``trajectory.info``).
    measured : Motion
        The measured motion on the trajectory's instants.
    inputs : DrivingInputs
        On the whole window.
    flexion_sim_rad : ndarray, shape (n, 6)
        :func:`flexion_angles` of the simulation.
    flexion_window_rad : ndarray, shape (n_window, 6)
        Measured flexion angles over the whole window (``flexion_meas_rad`` is its first n).
    flexion_dofs : tuple of int
        Velocity index of the y (flexion-axis) component of each joint of
        :data:`FLEXION_JOINTS`.
    tangent_error : ndarray, shape (n, nv)
        ``pin.difference(q_sim, q_meas)`` [m (root translation, pelvis frame), rad].
    pelvis_error_m : ndarray, shape (n,)
        ‖root position simulated − measured‖ (lab).
    """

    method: str
    step_s: float
    controlled: bool
    trajectory: fdyn.Trajectory
    measured: Motion
    inputs: DrivingInputs
    flexion_sim_rad: F64
    flexion_window_rad: F64
    flexion_dofs: tuple[int, ...]
    tangent_error: F64
    pelvis_error_m: F64

    @property
    def t_s(self) -> F64:
        return self.trajectory.t_s

    @property
    def flexion_meas_rad(self) -> F64:
        """Measured flexion angles on the trajectory's instants, shape (n, 6)."""
        return self.flexion_window_rad[: self.t_s.size]

    @property
    def window_s(self) -> float:
        """Length of the window asked for [s]."""
        return float(self.inputs.t_s[-1] - self.inputs.t_s[0])

    @property
    def completed(self) -> bool:
        """The run reached the end of the window."""
        return self.trajectory.t_s.size == self.inputs.t_s.size

    @property
    def flexion_error_rad(self) -> F64:
        """max over the six flexion angles of |simulated − measured|, shape (n,)."""
        return np.abs(self.flexion_sim_rad - self.flexion_meas_rad).max(axis=1)

    def time_to(self, *, angle_rad: float | None = None, position_m: float | None = None) -> float:
        """When the flexion error first exceeds ``angle_rad`` or the pelvis error
        ``position_m`` [s after the start]; ``inf`` if never within a completed window; the
        end of the run if it stopped or failed before reaching the threshold."""
        if (angle_rad is None) == (position_m is None):
            raise SimulationInputError("give exactly one of angle_rad, position_m")
        err = self.flexion_error_rad if angle_rad is not None else self.pelvis_error_m
        thr = angle_rad if angle_rad is not None else position_m
        out = time_to_threshold(self.t_s, err, float(thr))  # type: ignore[arg-type]
        if math.isinf(out) and not self.completed:
            return float(self.t_s[-1] - self.t_s[0])
        return out

    def max_error(self) -> dict[str, float]:
        """Largest tracking errors over the run: ``position_m`` (pelvis, lab) and
        ``angle_rad`` (every rotational DOF of ``pin.difference``: root + joints)."""
        return {"position_m": float(self.pelvis_error_m.max()),
                "angle_rad": float(np.abs(self.tangent_error[:, 3:]).max())}  # fmt: skip

    def max_effort(self) -> dict[str, float]:
        """Largest controller output (analogue of Fig. 4.20): ``force_N`` on the three root
        translations and ``torque_Nm`` on every rotational DOF; NaN without a controller."""
        c = self.trajectory.control
        if c is None:
            return {"force_N": math.nan, "torque_Nm": math.nan}
        return {"force_N": float(np.abs(c[:, :3]).max()), "torque_Nm": float(np.abs(c[:, 3:]).max())}

    def max_input(self) -> dict[str, float]:
        """Largest applied inputs for scale: ``force_N`` (largest foot force component) and
        ``torque_Nm`` (largest joint torque)."""
        f = max(float(np.abs(self.inputs.ankle_force_N[s]).max()) for s in SIDES)
        return {"force_N": f, "torque_Nm": float(np.abs(self.inputs.torque[:, 6:]).max())}


def build_problem(
    model: pin.Model,
    inputs: DrivingInputs,
    *,
    controller: fdyn.Controller | None = None,
    joint_moments: str = "lab",
) -> fdyn.ForwardDynamicsProblem:
    """The forward-dynamics problem driven by ``inputs`` (feet and joint torques, root free).

    Parameters
    ----------
    joint_moments : {"joint", "lab"}
        See :class:`AnkleWrenchForces`.
    """
    forces = AnkleWrenchForces(model, inputs, joint_moments=joint_moments)
    torque = GridSeries(inputs.t_s, inputs.torque) if joint_moments == "joint" else None
    return fdyn.ForwardDynamicsProblem(model, torque=torque, external_forces=forces, controller=controller)


def open_loop_growth_rate(
    model: pin.Model, inputs: DrivingInputs, index: int, *, joint_moments: str = "lab", eps: float = 1e-6
) -> float:
    """Largest real part of the eigenvalues of the open-loop dynamics linearized about the
    measured state at ``inputs.t_s[index]`` [1/s].

    The state is ``(δ, δ̇)`` with ``q = integrate(q_meas, δ)``; ``∂a/∂δ`` and ``∂a/∂v`` are
    central differences of :meth:`gaitlib.simulation.fdyn.ForwardDynamicsProblem.acceleration` with the
    inputs held as in :func:`simulate` (so the way the foot wrenches and joint torques follow
    the simulated segments is included).  A positive rate ``λ`` means that a small error
    grows like ``exp(λ t)``: with it an open-loop run cannot stay on the measured motion for
    much longer than ``ln(bound / initial error) / λ``.

    Returns
    -------
    float
        ``max Re(eig)`` [1/s].
    """
    problem = build_problem(model, inputs, joint_moments=joint_moments)
    t = float(inputs.t_s[index])
    q, v = inputs.measured.q[index], inputs.measured.v[index]
    nv = model.nv
    jac = np.zeros((2 * nv, 2 * nv))
    jac[:nv, nv:] = np.eye(nv)
    for i in range(nv):
        d = np.zeros(nv)
        d[i] = eps
        ap = problem.acceleration(t, pin.integrate(model, q, d), v)
        am = problem.acceleration(t, pin.integrate(model, q, -d), v)
        jac[nv:, i] = (ap - am) / (2 * eps)
        ap = problem.acceleration(t, q, v + d)
        am = problem.acceleration(t, q, v - d)
        jac[nv:, nv + i] = (ap - am) / (2 * eps)
    return float(np.linalg.eigvals(jac).real.max())


def simulate(
    model: pin.Model,
    inputs: DrivingInputs,
    *,
    controlled: bool = False,
    step_s: float | None = None,
    stop_angle_rad: float = math.radians(30.0),
    stop_position_m: float = 0.3,
    kp_per_kg: float = fdyn.THESIS_KP_PER_KG,
    td_s: float = fdyn.THESIS_TD_S,
    joint_moments: str = "lab",
) -> WindowRun:
    """Integrate ``inputs`` from the measured initial state with the trapezoidal rule.

    Parameters
    ----------
    model : pin.Model
    inputs : DrivingInputs
        Must be finite everywhere (:attr:`DrivingInputs.defined`); its grid is the step grid.
    controlled : bool
        Add the thesis's PD on every DOF (``PDController.thesis``: ``K_p = K̃_p m_i``,
        ``K_d = K_p T_d``, backward-difference rate Eq. (4.15)), reference = measured motion.
    step_s : float, optional
        Only a label check: if given it must match the grid's step.
    stop_angle_rad, stop_position_m : float
        An open-loop run is stopped once any rotational DOF is off by more than
        ``stop_angle_rad`` or the pelvis by ``stop_position_m`` (it has left the gait for
        good; saves time).  Newton failures end the run too (``trajectory.info``).
    kp_per_kg, td_s : float
        K̃_p and T_d of Eq. (4.16) for ``controlled``.
    joint_moments : {"joint", "lab"}
        How the joint torques are held while the simulation departs from the measurement:
        fixed in the distal joint frame (Pinocchio's generalized torque, ``"joint"``) or as
        lab-fixed couples (``"lab"``, the default: like the thesis's torques on absolute
        segment angles; :class:`AnkleWrenchForces`).  Identical on the measured motion.

    Returns
    -------
    WindowRun
    """
    t = inputs.t_s
    h = float(np.median(np.diff(t)))
    if step_s is not None and abs(h - step_s) > 1e-9:
        raise SimulationInputError(f"inputs are on a {h:g} s grid, not {step_s:g} s")
    if not inputs.defined:
        raise SimulationInputError(f"inputs of {inputs.method!r} are not finite on "
                                   f"[{t[0]:.3f}, {t[-1]:.3f}] s (sharing undefined there)")
    meas = inputs.measured
    reference = measured_reference(model, meas)
    ctrl = fdyn.PDController.thesis(model, reference, kp_per_kg=kp_per_kg, td_s=td_s) if controlled else None
    problem = build_problem(model, inputs, controller=ctrl, joint_moments=joint_moments)

    def stop(t_s: float, q: F64, v: F64) -> bool:
        e = pin.difference(model, q, reference(t_s)[0])
        return bool(np.abs(e[3:]).max() > stop_angle_rad or np.linalg.norm(q[:3] - reference(t_s)[0][:3]) > stop_position_m)

    traj = fdyn.integrate_trapezoidal(problem, meas.q[0], meas.v[0], t, stop=stop, on_failure="truncate")
    n = traj.t_s.size
    m = meas.select(slice(0, n))
    err = np.array([pin.difference(model, qm, qs) for qs, qm in zip(traj.q, m.q)])
    return WindowRun(
        method=inputs.method, step_s=round(h, 9), controlled=controlled, trajectory=traj, measured=m, inputs=inputs,
        flexion_sim_rad=flexion_angles(model, traj.q), flexion_window_rad=flexion_angles(model, meas.q),
        flexion_dofs=tuple(model.joints[model.getJointId(j)].idx_v + 1 for _, j, _ in FLEXION_JOINTS),
        tangent_error=err, pelvis_error_m=np.linalg.norm(traj.q[:, :3] - m.q[:, :3], axis=1),
    )  # fmt: skip


def simulate_window(
    res: TrialIDA,
    window: StrideWindow,
    *,
    method: str = "cfp",
    step_s: float = 1e-3,
    controlled: bool = False,
    resampled: ResampledIDA | None = None,
    **options: float,
) -> WindowRun:
    """Drive the trial model over one stride with the IDA of ``method`` (see :func:`simulate`).

    Parameters
    ----------
    res : TrialIDA
    window : StrideWindow
    method : {"cfp", "cfp1", "sta", "raw_plates"}
    step_s : float
        Integration step = grid on which the IDA is re-evaluated [s] (thesis: 1 ms; 10 ms fails).
    controlled : bool
        With the thesis's PD.
    resampled : ResampledIDA, optional
        :func:`gaitlib.kinetics.pipeline.resample_ida` on ``window.grid(step_s)``, to share between runs.
    **options
        Passed to :func:`simulate`.
    """
    t = window.grid(step_s)
    inputs = driving_inputs(res, t, method=method, resampled=resampled)
    return simulate(res.model, inputs, controlled=controlled, step_s=step_s, **options)


# ------------------------------------------------------------------------------ studies
def window_inputs(
    res: TrialIDA, window: StrideWindow, step_s: float, methods: Sequence[str]
) -> dict[str, DrivingInputs]:
    """:func:`driving_inputs` of several methods on one window, from one
    :func:`gaitlib.kinetics.pipeline.resample_ida` call."""
    t = window.grid(step_s)
    shared = tuple(m for m in methods if m not in _UNSHARED)
    rs = resample_ida(res, t, methods=shared)
    return {m: driving_inputs(res, t, method=m, resampled=rs) for m in methods}


def run_study(
    res: TrialIDA,
    windows: Sequence[StrideWindow],
    *,
    methods: Sequence[str] = ("cfp", "sta", "raw_plates"),
    steps_s: Sequence[float] = (1e-2, 1e-3),
    controlled: Sequence[bool] = (False, True),
    **options: float | str,
) -> dict[tuple[str, float, bool], list[WindowRun]]:
    """Every combination of method × step × (open loop, PD) on every window.

    Returns
    -------
    dict
        ``{(method, step_s, controlled): [WindowRun per window]}``.
    """
    out: dict[tuple[str, float, bool], list[WindowRun]] = {}
    for h in steps_s:
        for w in windows:
            inputs = window_inputs(res, w, h, methods)
            for m in methods:
                for c in controlled:
                    run = simulate(res.model, inputs[m], controlled=c, step_s=h, **options)  # type: ignore[arg-type]
                    out.setdefault((m, h, c), []).append(run)
    return out


def run_pelvis_driven(
    res: TrialIDA, windows: Sequence[StrideWindow], step_s: float, *, n_strides: float = 2.0, margin_s: float = 0.05,
    **options: float | str,
) -> list[WindowRun]:
    """Open-loop runs driven by the unshared IDA (``"pelvis_driven"``) from each window's start.

    These inputs need no sharing, so each window is lengthened to ``n_strides`` of its stride
    (:func:`extended_window`, ending ``margin_s`` before the trial's last frame) to see how
    long the motion is kept beyond one stride; pass the stride durations to
    :func:`open_loop_times` (``stride_s``) to express the times per stride.
    """
    end = float(res.motion.t_s[-1]) - margin_s
    runs = []
    for w in windows:
        t = extended_window(w, n_strides, end).grid(step_s)
        inputs = driving_inputs(res, t, method="pelvis_driven")
        runs.append(simulate(res.model, inputs, step_s=step_s, **options))  # type: ignore[arg-type]
    return runs


def open_loop_times(runs: Sequence[WindowRun], *, angle_deg: float = 1.0, position_m: float = 0.01,
                    stride_s: Sequence[float] | None = None) -> dict:
    """Per-run and median times to the flexion (``angle_deg``) and pelvis (``position_m``)
    thresholds [s]; ``inf`` (never reached) is reported as the window length.
    ``fraction_to_angle`` is the time to the angle threshold over the window, or over
    ``stride_s`` (one stride duration per run, s) when the windows are longer than a stride.

    Returns
    -------
    dict
        ``{"per_window": [{"start_s", "side", "to_angle_s", "to_position_s", "completed",
        "fraction_to_angle"}], "median_to_angle_s", "median_to_position_s",
        "median_fraction_to_angle"}``.
    """
    rows = []
    strides = [r.window_s for r in runs] if stride_s is None else list(stride_s)
    if len(strides) != len(runs):
        raise SimulationInputError(f"{len(strides)} stride durations for {len(runs)} runs")
    for r, stride in zip(runs, strides):
        ta = min(r.time_to(angle_rad=math.radians(angle_deg)), r.window_s)
        tp = min(r.time_to(position_m=position_m), r.window_s)
        rows.append({"start_s": float(r.inputs.t_s[0]), "to_angle_s": ta, "to_position_s": tp,
                     "completed": r.completed, "fraction_to_angle": ta / stride})  # fmt: skip
    return {"per_window": rows,
            "median_to_angle_s": float(np.median([x["to_angle_s"] for x in rows])),
            "median_to_position_s": float(np.median([x["to_position_s"] for x in rows])),
            "median_fraction_to_angle": float(np.median([x["fraction_to_angle"] for x in rows]))}  # fmt: skip


def pd_summary(runs: Sequence[WindowRun]) -> dict:
    """Largest PD tracking errors and efforts per run and over all runs (Figs. 4.19–4.20).

    Returns
    -------
    dict
        ``{"per_window": [{"start_s", "position_m", "angle_rad", "force_N", "torque_Nm",
        "completed"}], "max_error": {"position_m", "angle_rad"}, "max_effort": {"force_N",
        "torque_Nm"}, "max_input": {"force_N", "torque_Nm"}}``.
    """
    rows = []
    for r in runs:
        rows.append({"start_s": float(r.inputs.t_s[0]), **r.max_error(), **r.max_effort(), "completed": r.completed})
    inp = [r.max_input() for r in runs]
    return {"per_window": rows,
            "max_error": {k: max(x[k] for x in rows) for k in ("position_m", "angle_rad")},
            "max_effort": {k: max(x[k] for x in rows) for k in ("force_N", "torque_Nm")},
            "max_input": {k: max(x[k] for x in inp) for k in ("force_N", "torque_Nm")}}  # fmt: skip
