"""Kinematic consistency and independent coordinates (thesis Section 4.3).

From filtered markers to a rigid-body motion the inverse dynamics can use:

1. :func:`joint_targets` — joint centres and segment axes from markers (the HBM2 rules of
   :mod:`gaitlib.markersets`), after the sequential SSA filter (Section 4.3.1).
2. :func:`fit_subject_model` — the trial model (:func:`gaitlib.model.build_trial_model`) with
   segment lengths set to the mean marker-derived lengths, as the thesis's Table 3.4 lengths
   are means over its capture.
3. :func:`solve_consistency` — the configuration whose joint centres and segment axes best
   match the marker-derived ones under a diagonal weight W, frame by frame, warm-started.
   This is the Pinocchio counterpart of Eq. (4.1): ``min ½ rᵀ W r`` over the model's q, where
   the rigid-body constraints hold by construction (the thesis imposes them on natural
   coordinates with an augmented Lagrangian, Eq. 4.2). Weights as the thesis: lower-body
   targets 100, upper-body 1.
4. :func:`independent_coordinates` / :func:`state_from_independent` — the thesis's
   independent coordinates z (Section 4.3.2: root-joint position + absolute angles
   S = Sγ·Sβ·Sα of every segment) and back to Pinocchio's (q, v, a) given z, ż, z̈ from
   splines.

Orientation residuals are rotation vectors scaled by a length (``axis_length_m``, default
0.1 m) so that one weight matrix serves metres and radians: 1° of segment rotation costs as
much as 1.7 mm of joint-centre error.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from gaitlib.anthropometry import BodyParameters, TrialGeometry, bsp_trial, trial_geometry
from gaitlib.errors import ParameterError
from gaitlib.io import Trial
from gaitlib.kinematics import JointCentres, joint_centres
from gaitlib.protocol import Protocol, ProtocolTarget, ResolvedProtocol, detect_protocol, load_protocol
from gaitlib.signal import THESIS_SSA, butterworth_filter_runs, ssa_filter_runs
from gaitlib.model import angles_from_rotation, angular_velocity_map, build_trial_model, rotation_from_angles

__all__ = [
    "ConsistencyResult",
    "ConsistencyWarning",
    "SubjectModel",
    "TRIAL_TARGETS",
    "Target",
    "Targets",
    "fit_subject_model",
    "filter_markers",
    "independent_coordinates",
    "joint_targets",
    "parse_filter",
    "resolve_protocol",
    "model_targets",
    "raw_segment_lengths",
    "solve_consistency",
    "state_from_independent",
]


class ConsistencyWarning(UserWarning):
    """Some frames of the consistency solve did not converge."""


#: One term of the consistency objective: ``kind`` "point" (a rule joint centre matched by a
#: model frame's position) or "axes" (a segment's rule axes matched by a body frame's
#: rotation); ``source`` is the joint (``J2``) or segment (``RT``) id of the protocol.
Target = ProtocolTarget


#: The HBM2 protocol → trial model correspondence, thesis weights (lower body 100,
#: upper body 1; Section 4.3.1), in the order the earlier chapters used.
TRIAL_TARGETS: tuple[Target, ...] = tuple(sorted(
    load_protocol("hbm2").targets(),
    key=lambda t: (t.kind != "point", t.weight < 100.0 and t.kind == "point",
                   ["J1", "J2", "J3", "J12", "J15", "J13", "J16", "J14", "J17", "J4", "P", "RT", "RS", "RHF",
                    "LT", "LS", "LHF", "T"].index(t.source))))


@dataclass(frozen=True)
class Targets:
    """Marker-derived targets over time: joint centres ``(n, 3)`` and axes ``(n, 3, 3)``
    (columns u, v, w), keyed by marker-set id."""

    time_s: np.ndarray
    points: dict[str, np.ndarray]
    axes: dict[str, np.ndarray]

    def select(self, idx) -> Targets:
        return Targets(self.time_s[idx], {k: v[idx] for k, v in self.points.items()},
                       {k: v[idx] for k, v in self.axes.items()})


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
        opts = dict(THESIS_SSA) if ssa is None else dict(ssa)
        filt = ssa_filter_runs(stacked, **opts) if opts else stacked
    else:
        filt = butterworth_filter_runs(stacked, hz, rate_hz)
    return {k: filt[:, i] for i, k in enumerate(markers)}


def resolve_protocol(trial: Trial, protocol: str | Protocol | None = None) -> ResolvedProtocol:
    """The trial's protocol: the named one (checked against the file's labels) or the
    shipped one detected from the labels (``None`` or ``"auto"``)."""
    if protocol is None or protocol == "auto":
        return detect_protocol(trial.labels, path=str(trial.path))
    r = load_protocol(protocol).resolve(trial.labels)
    if not r.ok:
        from gaitlib.io import MissingMarkersError

        raise MissingMarkersError(trial.path, list(r.missing))
    return r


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
        Default: detected from the trial's labels (:func:`gaitlib.protocol.detect_protocol`).
    filter : {"ssa", "butterworth:HZ", "none"}
        Marker filter (thesis: SSA, window 10, 2 components, 3 passes; see ``ssa``).
    lumbar_dz_m : float, optional
        HBM2 only (``trial_template`` builder): height of the lumbar joint J1 above the
        hip-centre midpoint along the pelvis w axis; default the de Leva lower-trunk length
        for the subject's height, so that J1 sits where the trial model's pelvis ends.
    params : mapping, optional
        Subject parameters overriding the C3D ``PROCESSING`` values
        (:func:`gaitlib.subject.protocol_parameters`).

    Returns
    -------
    Targets, JointCentres
        Points and axes of every protocol target (NaN where a needed marker is missing).
    """
    resolved = protocol if isinstance(protocol, ResolvedProtocol) else resolve_protocol(trial, protocol)
    ms = resolved.markerset
    markers = {mid: trial.marker(lab) for mid, lab in resolved.label_of.items()}
    markers = filter_markers(markers, filter=filter, rate_hz=trial.marker_rate_hz, ssa=ssa)
    height = trial.subject.require_height() if height_m is None else float(height_m)
    if resolved.protocol.builder == "trial_template":
        if lumbar_dz_m is None:
            lumbar_dz_m = trial_geometry(height).pelvis_height_m
        values = {"lumbar_dx": 0.0, "lumbar_dz": float(lumbar_dz_m)}
    else:
        from gaitlib.subject import protocol_parameters

        mass = trial.subject.mass_kg if mass_kg is None else float(mass_kg)
        values, _ = protocol_parameters(resolved, trial.subject.processing, height_m=height,
                                        mass_kg=mass if mass else float("nan"), overrides=params,
                                        path=str(trial.path))
    values["height_m"] = height
    jc = joint_centres(ms, markers, params={**values, **dict(params or {})})
    spec = resolved.protocol.targets()
    points = {t.source: jc.joint(t.source) if t.source in ms.joints else jc.values[t.source]
              for t in spec if t.kind == "point"}
    axes = {t.source: jc.axes(t.source) for t in spec if t.kind == "axes"}
    return Targets(trial.time_s, points, axes), jc


def raw_segment_lengths(targets: Targets) -> dict[str, np.ndarray]:
    """Thigh and shank lengths from marker-derived joint centres, (n,) each in m: the raw
    inconsistency the consistency solve removes (analogue of thesis Fig. 4.6)."""
    P = targets.points
    pairs = {"thigh_r": ("J2", "J12"), "thigh_l": ("J3", "J15"), "shank_r": ("J12", "J13"), "shank_l": ("J15", "J16")}
    return {k: np.linalg.norm(P[a] - P[b], axis=1) for k, (a, b) in pairs.items()}


@dataclass(frozen=True)
class SubjectModel:
    """The trial model scaled to the subject, with the frames the targets need."""

    model: pin.Model
    bsp: BodyParameters
    geometry: TrialGeometry | None
    targets: tuple[Target, ...]
    side_lengths_m: dict[str, float]


def _in_frame(axes: np.ndarray, origin: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Mean coordinates of ``point`` in the moving frame (origin, axes), shape (3,)."""
    local = np.einsum("nji,nj->ni", axes, point - origin)
    return np.nanmean(local, axis=0)


def fit_subject_model(
    trial: Trial, targets: Targets, centres: JointCentres | None = None, *,
    protocol: str | Protocol | ResolvedProtocol | None = None, bsp: str = "de_leva",
    mass_kg: float | None = None, height_m: float | None = None, sex: str = "male",
    measurements: Mapping[str, float] | None = None,
) -> SubjectModel:
    """The subject's model for the protocol (:mod:`gaitlib.subject` for the generic
    ``"measured"`` builder, :func:`_fit_trial_template` for HBM2's ``"trial_template"``).

    Parameters
    ----------
    trial, targets, centres
        From :func:`joint_targets` (``centres`` is needed by the measured builder).
    protocol : optional
        Default: detected from the trial's labels.
    bsp : str or path
        Body-segment parameters (:data:`gaitlib.subject.BSP_SOURCES` or a TOML file);
        the trial template always uses de Leva.
    measurements : mapping, optional
        Thesis Table 3.2 measurements (``A5``: right mid-thigh circumference, m, …) for
        ``bsp="vaughan"``.
    """
    from gaitlib.subject import bsp_for_protocol, build_subject_model, measure_geometry

    resolved = protocol if isinstance(protocol, ResolvedProtocol) else resolve_protocol(trial, protocol)
    if resolved.protocol.builder == "trial_template":
        if str(bsp) != "de_leva":
            raise ParameterError(f"protocol {resolved.protocol.name!r} uses the trial template model (de Leva BSP); "
                             f"--bsp {bsp} needs the measured builder")
        return _fit_trial_template(trial, targets, resolved, mass_kg=mass_kg, height_m=height_m, sex=sex)
    if centres is None:
        raise ValueError("the measured model builder needs the JointCentres of joint_targets()")
    mass = trial.subject.require_mass() if mass_kg is None else float(mass_kg)
    proto = resolved.protocol
    values = {mid: trial.marker(lab) for mid, lab in resolved.label_of.items()} | dict(centres.values)
    axes = {b.segment: targets.axes[b.segment] for b in proto.bodies}
    geo = measure_geometry(proto, values, axes)
    params = bsp_for_protocol(proto, geo, bsp, mass_kg=mass, sex=sex, measurements=measurements)
    model = build_subject_model(proto, geo, params)
    lengths = {b.name: float(np.linalg.norm(geo.points[b.name][b.com_to] - geo.points[b.name][b.com_from]))
               for b in proto.bodies}
    return SubjectModel(model=model, bsp=params, geometry=None, targets=proto.targets(), side_lengths_m=lengths)


def _fit_trial_template(
    trial: Trial, targets: Targets, resolved: ResolvedProtocol, *, mass_kg: float | None = None,
    height_m: float | None = None, sex: str = "male",
) -> SubjectModel:
    """Trial model with the subject's mean marker-derived geometry.

    Thigh and shank lengths are the mean hip–knee and knee–ankle distances (both sides
    averaged: the model is symmetric), the hip half-width half the mean inter-hip distance,
    the HAT height (lumbar to trunk top) the mean J1–J4 distance (split between de Leva's
    middle and upper trunk in their proportion), the heel offset and ankle height the mean
    heel-marker position in the foot frame. BSP: de Leva (1996) for the subject's mass and
    height with these lengths.
    """
    mass = trial.subject.require_mass() if mass_kg is None else float(mass_kg)
    height = trial.subject.require_height() if height_m is None else float(height_m)
    P = targets.points
    dist = {k: float(np.nanmean(v)) for k, v in raw_segment_lengths(targets).items()}
    dist |= {k: float(np.nanmean(np.linalg.norm(P[a] - P[b], axis=1)))
             for k, (a, b) in {"hips": ("J2", "J3"), "trunk": ("J1", "J4")}.items()}
    base = trial_geometry(height, sex=sex)
    heel_r = _in_frame(targets.axes["RHF"], P["J13"], trial.marker(resolved.feet["right"][0]))
    heel_l = _in_frame(targets.axes["LHF"], P["J16"], trial.marker(resolved.feet["left"][0]))
    heel = 0.5 * (heel_r + heel_l)
    trunk_scale = dist["trunk"] / (base.middle_trunk_m + base.upper_trunk_m)
    geometry = replace(
        base,
        hip_half_width_m=0.5 * dist["hips"],
        thigh_length_m=0.5 * (dist["thigh_r"] + dist["thigh_l"]),
        shank_length_m=0.5 * (dist["shank_r"] + dist["shank_l"]),
        heel_offset_m=float(-heel[0]),
        ankle_height_m=float(-heel[2]),
        middle_trunk_m=base.middle_trunk_m * trunk_scale,
        upper_trunk_m=base.upper_trunk_m * trunk_scale,
    )
    bsp = bsp_trial(mass, height, sex=sex, geometry=geometry)
    fore_r = _in_frame(targets.axes["RHF"], P["J13"], P["J14"])
    fore_l = _in_frame(targets.axes["LHF"], P["J16"], P["J17"])
    fore = 0.5 * (fore_r + fore_l)
    y = 0.5 * (fore_r[1] - fore_l[1])  # mirror-symmetric model: right y = −left y
    extra = {
        "J_trunk_top": ("hat", np.array([0.0, 0.0, dist["trunk"]])),
        "J_forefoot_r": ("foot_r", np.array([fore[0], y, fore[2]])),
        "J_forefoot_l": ("foot_l", np.array([fore[0], -y, fore[2]])),
    }
    model = build_trial_model(bsp, geometry=geometry, markers=extra)
    return SubjectModel(model=model, bsp=bsp, geometry=geometry, targets=TRIAL_TARGETS, side_lengths_m=dist)


@dataclass(frozen=True)
class ConsistencyResult:
    """Output of :func:`solve_consistency`.

    Attributes
    ----------
    q : ndarray, shape (n_frames, nq)
    residual_rms_m : ndarray, shape (n_frames,)
        Unweighted RMS of the point residuals (m) at the solution.
    angle_rms_rad : ndarray, shape (n_frames,)
        RMS of the axis residuals (rad).
    iterations : ndarray of int, shape (n_frames,)
    converged : ndarray of bool, shape (n_frames,)
    seconds_per_frame : float
    undetermined : dict
        Body frame → (n_frames,) bool, frames where its axes target was missing.
    """

    q: np.ndarray
    residual_rms_m: np.ndarray
    angle_rms_rad: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    seconds_per_frame: float
    undetermined: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def undetermined_frames(self) -> np.ndarray:
        """Frames where some body's orientation had no valid target (a needed marker
        missing), shape (n_frames,) bool: its pose there is held, not measured."""
        out = np.zeros(len(self.q), dtype=bool)
        for m in self.undetermined.values():
            out |= m
        return out


def model_targets(model: pin.Model, q: np.ndarray, targets: tuple[Target, ...]) -> Targets:
    """The targets a configuration history produces (for synthetic tests and residuals)."""
    data = model.createData()
    q = np.atleast_2d(q)
    points = {t.source: np.zeros((len(q), 3)) for t in targets if t.kind == "point"}
    axes = {t.source: np.zeros((len(q), 3, 3)) for t in targets if t.kind == "axes"}
    ids = {t.source: model.getFrameId(t.frame) for t in targets}
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        for t in targets:
            M = data.oMf[ids[t.source]]
            if t.kind == "point":
                points[t.source][k] = M.translation
            else:
                axes[t.source][k] = M.rotation
    return Targets(np.arange(len(q), dtype=float), points, axes)


def solve_consistency(
    model: pin.Model,
    targets: Targets,
    spec: tuple[Target, ...] = TRIAL_TARGETS,
    *,
    q0: np.ndarray | None = None,
    axis_length_m: float = 0.1,
    tol: float = 1e-8,
    max_iter: int = 50,
    damping: float = 1e-10,
    batched: bool | None = None,
    workers: int | None = None,
) -> ConsistencyResult:
    """Weighted least-squares configuration per frame (Pinocchio counterpart of Eq. 4.1).

    Minimises ``½ Σ w_i ‖r_i(q)‖²`` with point residuals ``r = p_model − p_target`` (m) and
    axis residuals ``r = ℓ · log₃(R_targetᵀ R_model)`` (ℓ = ``axis_length_m``), by damped
    Gauss–Newton on the configuration manifold (``pin.integrate``), Jacobians from
    ``pin.computeFrameJacobian`` (``Jlog₃`` for the rotations). Stops when ‖Δq‖ < ``tol``
    (thesis ε = 1e-8); frames that reach ``max_iter`` are flagged and reported in a
    :class:`ConsistencyWarning`.

    Two solvers of the same per-frame problem (same residuals, Jacobians, damping and stopping
    rule; their solutions agree to the tolerance):

    * frame by frame (``batched=False``; the default when ``q0`` is given or for fewer than
      8 frames, e.g. a stream's single frame): each frame starts from the previous solution,
      Pinocchio's kinematics and Jacobians per iteration;
    * all frames at once (``batched=True``; the default otherwise, for a free-flyer model
      with spherical joints): every frame starts from the pose its own axes targets give
      (each segment's rotation, the root at the first point target), and the Gauss–Newton
      iterations run for all unconverged frames together as array operations (forward
      kinematics, frame Jacobians and the normal equations in NumPy). Frames with a missing
      target, a residual rotation near π or no convergence are then solved frame by frame,
      starting from the previous frame's solution. Other joint types use the frame-by-frame solver.

    Parameters
    ----------
    model : pin.Model
    targets : Targets
        From :func:`joint_targets` (keys are marker-set ids, matched through ``spec``).
    spec : tuple of Target
    q0 : ndarray (nq,), optional
        Start of the first frame of the frame-by-frame solver; default: reference posture at
        the first root target. Giving it selects the frame-by-frame solver unless
        ``batched=True`` (then it only starts frame 0 if that frame falls back).
    batched : bool, optional
        Choose the solver (see above); default automatic.
    workers : int, optional
        Threads of the all-frames solver, each on its own block of frames (NumPy releases the
        GIL in its array kernels); default: the cores this process may use. Every frame's
        iterations are its own, so the solution does not depend on the number of workers.
    """
    data = model.createData()
    n = len(targets.time_s)
    fids = [model.getFrameId(t.frame) for t in spec]
    for t, fid in zip(spec, fids):
        if fid >= model.nframes:
            raise KeyError(f"model {model.name!r} has no frame {t.frame!r} (target {t.source})")
    sqrt_w = np.concatenate([np.full(3, np.sqrt(t.weight)) for t in spec])
    root = next(t for t in spec if t.kind == "point")
    q0_given = q0 is not None
    if q0 is None and n:
        q0 = pin.neutral(model)
        p0 = targets.points[root.source]
        q0[:3] = p0[np.flatnonzero(np.isfinite(p0).all(axis=1))[0]]
    Q = np.zeros((n, model.nq))
    res_m = np.zeros(n)
    res_rad = np.zeros(n)
    iters = np.zeros(n, dtype=int)
    conv = np.zeros(n, dtype=bool)
    valid = np.column_stack([
        np.isfinite(targets.points[t.source]).all(axis=1) if t.kind == "point"
        else np.isfinite(targets.axes[t.source]).all(axis=(1, 2)) for t in spec])
    n_res = 3 * len(spec)
    is_pt = np.repeat([t.kind == "point" for t in spec], 3)
    r = np.zeros(n_res)
    J = np.zeros((n_res, model.nv))
    eye = np.eye(model.nv)
    start = time.perf_counter()
    tree = _tree(model)
    if batched is None:
        batched = not q0_given and n >= _BATCH_MIN_FRAMES
    todo = np.arange(n)
    if batched and tree is not None and n:
        todo = _solve_all_frames_threaded(model, tree, targets, spec, fids, valid, sqrt_w, is_pt, Q, res_m, res_rad,
                                          iters, conv, axis_length_m=axis_length_m, tol=tol, max_iter=max_iter,
                                          damping=damping, workers=workers)
    for k in todo:  # frame by frame, each from the previous frame's solution
        q = np.array(Q[k - 1] if k > 0 else q0, dtype=float)
        for it in range(1, max_iter + 1):
            pin.forwardKinematics(model, data, q)
            pin.updateFramePlacements(model, data)
            pin.computeJointJacobians(model, data, q)
            for i, (t, fid) in enumerate(zip(spec, fids)):
                M = data.oMf[fid]
                rows = slice(3 * i, 3 * i + 3)
                if not valid[k, i]:  # a marker the rule needs is missing: zero weight (Eq. 4.1)
                    r[rows] = 0.0
                    J[rows] = 0.0
                elif t.kind == "point":
                    r[rows] = M.translation - targets.points[t.source][k]
                    J[rows] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
                else:
                    Rerr = targets.axes[t.source][k].T @ M.rotation
                    r[rows] = axis_length_m * pin.log3(Rerr)
                    J[rows] = axis_length_m * pin.Jlog3(Rerr) @ pin.getFrameJacobian(model, data, fid, pin.LOCAL)[3:]
            rw = sqrt_w * r
            Jw = sqrt_w[:, None] * J
            dq = np.linalg.solve(Jw.T @ Jw + damping * eye, -Jw.T @ rw)
            q = pin.integrate(model, q, dq)
            if np.linalg.norm(dq) < tol:
                conv[k] = True
                break
        iters[k] = it
        Q[k] = q
        res_m[k], res_rad[k] = _residual_rms(r[None], valid[k:k + 1], is_pt, axis_length_m)
    elapsed = time.perf_counter() - start
    if not conv.all():
        bad = np.flatnonzero(~conv)
        warnings.warn(f"consistency solve did not converge in {max_iter} iterations at {bad.size} "
                      f"frame(s): {bad[:10].tolist()}{' …' if bad.size > 10 else ''}", ConsistencyWarning,
                      stacklevel=2)
    undetermined = {t.frame: ~valid[:, i] for i, t in enumerate(spec) if t.kind == "axes" and not valid[:, i].all()}
    return ConsistencyResult(q=Q, residual_rms_m=res_m, angle_rms_rad=res_rad, iterations=iters,
                             converged=conv, seconds_per_frame=elapsed / max(n, 1), undetermined=undetermined)


def _residual_rms(r: np.ndarray, valid: np.ndarray, is_pt: np.ndarray, axis_length_m: float):
    """Unweighted RMS of the valid point residuals (m) and axis residuals (rad) of rows
    ``r`` (m, n_res); NaN where a frame has none."""
    ok = np.repeat(valid, 3, axis=1)
    pt, ax = ok & is_pt, ok & ~is_pt
    with np.errstate(invalid="ignore", divide="ignore"):
        rm = np.sqrt(np.sum(np.where(pt, r, 0.0) ** 2, axis=1) / pt.sum(axis=1))
        ra = np.sqrt(np.sum(np.where(ax, r / axis_length_m, 0.0) ** 2, axis=1) / ax.sum(axis=1))
    return (rm[0], ra[0]) if len(r) == 1 else (rm, ra)


# ------------------------------------------------------------- all frames at once (batched)

#: Below this many frames (a stream's single frame, tiny tests) the frame-by-frame solver is used.
_BATCH_MIN_FRAMES = 8
#: Residual rotations larger than this (rad) are left to the frame-by-frame solver (log₃ near π).
_BATCH_MAX_ANGLE_RAD = 3.0
#: The batched solve forms and inverts the Gauss–Newton matrix JᵀWJ + λI at its first
#: iterations only, then keeps it (chord method): the step still vanishes exactly where the
#: gradient JᵀWr does, so the solution is the same; the convergence rate barely changes as
#: the Jacobian hardly moves once the first steps are taken.
_BATCH_NEW_HESSIAN_ITERATIONS = 2


@dataclass(frozen=True)
class _Tree:
    """What the batched kinematics needs of a free-flyer + spherical-joint model."""

    parents: tuple[int, ...]        # parent joint of joint j (index j − 1), 0 = universe
    placement_R: np.ndarray         # (nj, 3, 3) joint placements in the parent joint frame
    placement_t: np.ndarray         # (nj, 3)
    idx_q: tuple[int, ...]
    idx_v: tuple[int, ...]
    support: tuple[tuple[int, ...], ...]  # joints from the root to joint j, inclusive


def _tree(model: pin.Model) -> _Tree | None:
    """The model's tree if it is a free-flyer root with identity placement followed by
    spherical joints only (the trial and measured models), else None."""
    nj = model.njoints - 1
    if nj < 1 or model.joints[1].shortname() != "JointModelFreeFlyer" or not model.jointPlacements[1].isIdentity():
        return None
    if any(model.joints[j].shortname() != "JointModelSpherical" for j in range(2, model.njoints)):
        return None
    parents = tuple(int(model.parents[j]) for j in range(1, model.njoints))
    support = []
    for j in range(1, model.njoints):
        chain, k = [], j
        while k > 0:
            chain.append(k)
            k = int(model.parents[k])
        support.append(tuple(reversed(chain)))
    return _Tree(parents=parents,
                 placement_R=np.array([model.jointPlacements[j].rotation for j in range(1, model.njoints)]),
                 placement_t=np.array([model.jointPlacements[j].translation for j in range(1, model.njoints)]),
                 idx_q=tuple(model.joints[j].idx_q for j in range(1, model.njoints)),
                 idx_v=tuple(model.joints[j].idx_v for j in range(1, model.njoints)),
                 support=tuple(support))


def _skew_batch(w: np.ndarray) -> np.ndarray:
    """[w]ₓ of each row of ``w`` (m, 3) → (m, 3, 3)."""
    z = np.zeros(len(w))
    return np.stack([np.stack([z, -w[:, 2], w[:, 1]], -1),
                     np.stack([w[:, 2], z, -w[:, 0]], -1),
                     np.stack([-w[:, 1], w[:, 0], z], -1)], -2)


def _log3_batch(R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation vectors ω = log₃(R) (m, 3) and angles θ = |ω| (m,) of rotations (m, 3, 3)
    below π (θ/(2 sin θ) · vee(R − Rᵀ); Taylor series near 0)."""
    cos = np.clip(0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0), -1.0, 1.0)
    theta = np.arccos(cos)
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    small = theta < 1e-4
    sin = np.sin(theta)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    return f[:, None] * vee, theta


def _jlog3_batch(w: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Jacobian of log₃ (as ``pinocchio.Jlog3``): I + ½[ω]ₓ + c(θ)[ω]ₓ², c = 1/θ² − (1 + cos θ)/(2θ sin θ)."""
    W = _skew_batch(w)
    small = theta < 1e-4
    t = np.where(small, 1.0, theta)
    c = np.where(small, 1.0 / 12.0 + theta**2 / 720.0, 1.0 / t**2 - (1.0 + np.cos(t)) / (2.0 * t * np.sin(t)))
    return np.eye(3) + 0.5 * W + c[:, None, None] * (W @ W)


def _exp3_quaternion(w: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of exp₃(ω) for rows of ``w`` (m, 3)."""
    theta = np.linalg.norm(w, axis=1)
    small = theta < 1e-6
    s = np.where(small, 0.5 - theta**2 / 48.0, np.sin(0.5 * theta) / np.where(small, 1.0, theta))
    return np.column_stack([s[:, None] * w, np.cos(0.5 * theta)])


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a ⊗ b of quaternions stored (x, y, z, w), (m, 4), normalised."""
    av, aw, bv, bw = a[:, :3], a[:, 3:], b[:, :3], b[:, 3:]
    out = np.column_stack([aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, axis=1, keepdims=True)])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def _integrate_batch(tree: _Tree, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """``pinocchio.integrate`` for every row: the free-flyer moves by exp₆ of its local
    twist (p ← p + R·V(ω)·v, R ← R·exp₃(ω)), each spherical joint by R ← R·exp₃(ω)."""
    from gaitlib.dynamics import _quaternion_matrices

    q = q.copy()
    v, w = dq[:, 0:3], dq[:, 3:6]
    theta = np.linalg.norm(w, axis=1)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    c1 = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    c2 = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (t - np.sin(t)) / t**3)
    W = _skew_batch(w)
    Vv = v + c1[:, None] * np.einsum("nij,nj->ni", W, v) + c2[:, None] * np.einsum("nij,nj->ni", W @ W, v)
    R0 = _quaternion_matrices(q[:, 3:7])
    q[:, :3] += np.einsum("nij,nj->ni", R0, Vv)
    q[:, 3:7] = _quaternion_product(q[:, 3:7], _exp3_quaternion(w))
    for iq, iv in zip(tree.idx_q[1:], tree.idx_v[1:]):
        q[:, iq:iq + 4] = _quaternion_product(q[:, iq:iq + 4], _exp3_quaternion(dq[:, iv:iv + 3]))
    return q


def _joint_placements_batch(tree: _Tree, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (n, nj, 3, 3) and origins (n, nj, 3) of every joint (index j − 1)
    for configurations q (n, nq): the forward kinematics of ``pinocchio.forwardKinematics``
    (``oMi``) for all frames at once."""
    from gaitlib.dynamics import _quaternion_matrices

    n, nj = len(q), len(tree.parents)
    R = np.empty((n, nj, 3, 3))
    p = np.empty((n, nj, 3))
    R[:, 0] = _quaternion_matrices(q[:, 3:7])
    p[:, 0] = q[:, :3]
    for c in range(1, nj):
        par = tree.parents[c] - 1
        iq = tree.idx_q[c]
        Rp = R[:, par] @ tree.placement_R[c]
        R[:, c] = Rp @ _quaternion_matrices(q[:, iq:iq + 4])
        p[:, c] = p[:, par] + R[:, par] @ tree.placement_t[c]
    return R, p


def _rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotations (m, 3, 3), for all at once by the same
    arithmetic as Eigen's (and so ``pinocchio.Quaternion(R)``'s) conversion: from the trace
    when it is positive, else pivoting on the largest diagonal entry."""
    R = np.asarray(R, dtype=float)
    m = len(R)
    out = np.empty((m, 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    pos = tr > 0.0
    if pos.any():
        Rp = R[pos]
        t = np.sqrt(tr[pos] + 1.0)
        out[pos, 3] = 0.5 * t
        t = 0.5 / t
        out[pos, 0] = (Rp[:, 2, 1] - Rp[:, 1, 2]) * t
        out[pos, 1] = (Rp[:, 0, 2] - Rp[:, 2, 0]) * t
        out[pos, 2] = (Rp[:, 1, 0] - Rp[:, 0, 1]) * t
    piv = np.zeros(m, dtype=int)
    piv[R[:, 1, 1] > R[:, 0, 0]] = 1
    piv[R[:, 2, 2] > R[np.arange(m), piv, piv]] = 2
    for i in range(3):
        rows = ~pos & (piv == i)
        if not rows.any():
            continue
        j, k = (i + 1) % 3, (i + 2) % 3
        Rr = R[rows]
        t = np.sqrt(Rr[:, i, i] - Rr[:, j, j] - Rr[:, k, k] + 1.0)
        out[rows, i] = 0.5 * t
        t = 0.5 / t
        out[rows, 3] = (Rr[:, k, j] - Rr[:, j, k]) * t
        out[rows, j] = (Rr[:, j, i] + Rr[:, i, j]) * t
        out[rows, k] = (Rr[:, k, i] + Rr[:, i, k]) * t
    return out


def _world_jacobians(tree: _Tree, R: np.ndarray, p: np.ndarray, nv: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """World-frame Jacobians of every joint's body, all frames at once: ``A[c]`` (n, 3, nv)
    maps q̇ to the body's angular velocity, ``L[c]`` to the velocity of the body point at
    the world origin, so that a point p of the body moves at ``(L[c] − [p]ₓ A[c]) q̇``
    (Pinocchio's ``WORLD`` joint Jacobian, split in its two halves). Free-flyer: linear
    columns ``R₀`` (velocity in the root frame), angular ``A = R₀``, ``L = [p₀]ₓ R₀``;
    spherical joint c: ``A = R_c``, ``L = [p_c]ₓ R_c``."""
    n = len(R)
    A: list[np.ndarray] = []
    L: list[np.ndarray] = []
    for c, parent in enumerate(tree.parents):
        if parent == 0:
            Ac, Lc = np.zeros((n, 3, nv)), np.zeros((n, 3, nv))
        else:
            Ac, Lc = A[parent - 1].copy(), L[parent - 1].copy()
        iv = tree.idx_v[c]
        moment_arm = _skew_batch(p[:, c]) @ R[:, c]
        if c == 0:
            Lc[:, :, iv:iv + 3] = R[:, 0]
            iv += 3
        Ac[:, :, iv:iv + 3] = R[:, c]
        Lc[:, :, iv:iv + 3] = moment_arm
        A.append(Ac)
        L.append(Lc)
    return A, L


def _initial_poses(model: pin.Model, tree: _Tree, targets: Targets, spec: tuple[Target, ...],
                   fids: list[int]) -> np.ndarray:
    """Start of the batched solve, (n, nq): each joint's world rotation from an axes target
    of a frame on it (``R_joint = R_target · R_frameᵀ``; joints without one keep the
    reference posture relative to their parent), the root origin at the first point target."""
    n, nj = len(targets.time_s), len(tree.parents)
    world: list[np.ndarray | None] = [None] * nj
    for t, fid in zip(spec, fids):
        f = model.frames[fid]
        c = f.parentJoint - 1
        if t.kind == "axes" and c >= 0 and world[c] is None:
            world[c] = targets.axes[t.source] @ f.placement.rotation.T
    q = np.tile(pin.neutral(model), (n, 1))
    Rw = np.empty((n, nj, 3, 3))
    for c in range(nj):
        par = tree.parents[c] - 1
        base = tree.placement_R[c] if par < 0 else Rw[:, par] @ tree.placement_R[c]
        Rw[:, c] = world[c] if world[c] is not None else np.broadcast_to(base, (n, 3, 3))
        rel = Rw[:, c] if par < 0 else np.swapaxes(base, -1, -2) @ Rw[:, c]
        iq = tree.idx_q[c] + (3 if c == 0 else 0)
        ok = np.isfinite(rel).all(axis=(1, 2))
        q[ok, iq:iq + 4] = _rotation_to_quaternion(rel[ok])
    root = next((t, fid) for t, fid in zip(spec, fids) if t.kind == "point")
    f = model.frames[root[1]]
    p = targets.points[root[0].source]
    q[:, :3] = p - (Rw[:, 0] @ f.placement.translation if f.parentJoint == 1 else 0.0)
    return q


#: Fewest frames per thread of the all-frames solver (below it one thread does all).
_FRAMES_PER_WORKER = 200


def _solve_all_frames_threaded(model: pin.Model, tree: _Tree, targets: Targets, spec: tuple[Target, ...],
                               fids: list[int], valid: np.ndarray, sqrt_w: np.ndarray, is_pt: np.ndarray,
                               Q: np.ndarray, res_m: np.ndarray, res_rad: np.ndarray, iters: np.ndarray,
                               conv: np.ndarray, *, workers: int | None, **options) -> np.ndarray:
    """:func:`_solve_all_frames` on contiguous blocks of frames, one thread each; returns the
    frames left for the frame-by-frame solver (all blocks together, in order)."""
    from gaitlib.signal import _available_cores

    n = len(targets.time_s)
    k = _available_cores() if workers is None else max(int(workers), 1)
    k = max(1, min(k, n // _FRAMES_PER_WORKER))
    if k == 1:
        return _solve_all_frames(model, tree, targets, spec, fids, valid, sqrt_w, is_pt, Q, res_m, res_rad, iters,
                                 conv, **options)
    from concurrent.futures import ThreadPoolExecutor

    blocks = np.array_split(np.arange(n), k)

    def solve(idx: np.ndarray) -> np.ndarray:
        sl = slice(idx[0], idx[-1] + 1)  # basic slices: views, filled in place
        left = _solve_all_frames(model, tree, targets.select(sl), spec, fids, valid[sl], sqrt_w, is_pt, Q[sl],
                                 res_m[sl], res_rad[sl], iters[sl], conv[sl], **options)
        return left + idx[0]

    with ThreadPoolExecutor(max_workers=k) as pool:
        return np.concatenate(list(pool.map(solve, blocks)))


def _solve_all_frames(model: pin.Model, tree: _Tree, targets: Targets, spec: tuple[Target, ...], fids: list[int],
                      valid: np.ndarray, sqrt_w: np.ndarray, is_pt: np.ndarray, Q: np.ndarray, res_m: np.ndarray,
                      res_rad: np.ndarray, iters: np.ndarray, conv: np.ndarray, *, axis_length_m: float, tol: float,
                      max_iter: int, damping: float) -> np.ndarray:
    """The Gauss–Newton iterations of :func:`solve_consistency` (Eq. 4.1) for all frames at
    once; fills ``Q``, ``res_m``, ``res_rad``, ``iters``, ``conv`` in place for the frames it
    solves and returns the indices of the others (a target missing, a residual rotation
    near π, or not converged) for the frame-by-frame solver.

    Per frame the same problem as the frame-by-frame loop: point rows ``p_f − p_target`` with
    the frame's world-aligned linear Jacobian (free-flyer: R for the translation, −[p − p₀]ₓR
    for its local rotation; spherical joint c: −[p − p_c]ₓR_c), axis rows
    ``ℓ·log₃(R_targetᵀ R_f)`` with ``ℓ·Jlog₃·R_fᵀ R_c``; Δq from the damped normal equations;
    ``pinocchio.integrate``'s update (:func:`_integrate_batch`)."""
    n, nv = len(targets.time_s), model.nv
    frames = [model.frames[f] for f in fids]
    fjoint = [f.parentJoint - 1 for f in frames]
    fR = [f.placement.rotation for f in frames]
    ft = [f.placement.translation for f in frames]
    eligible = valid.all(axis=1)
    q = _initial_poses(model, tree, targets, spec, fids)
    active = np.flatnonzero(eligible)
    tgt_pts = [targets.points[t.source] if t.kind == "point" else None for t in spec]
    tgt_axT = [np.swapaxes(targets.axes[t.source], -1, -2) if t.kind == "axes" else None for t in spec]
    eye = damping * np.eye(nv)
    weight = sqrt_w**2
    keep = H_inv = None
    for it in range(1, max_iter + 1):
        if not active.size:
            break
        m = active.size
        qa = q[active]
        R, p = _joint_placements_batch(tree, qa)
        A, L = _world_jacobians(tree, R, p, nv)
        r = np.empty((m, 3 * len(spec)))
        J = np.empty((m, 3 * len(spec), nv))
        too_far = np.zeros(m, dtype=bool)
        for i, t in enumerate(spec):
            c = fjoint[i]
            rows = slice(3 * i, 3 * i + 3)
            if t.kind == "point":
                pf = p[:, c] + R[:, c] @ ft[i]
                r[:, rows] = pf - tgt_pts[i][active]
                J[:, rows] = L[c] - _skew_batch(pf) @ A[c]  # velocity of the point pf
            else:
                Rf = R[:, c] @ fR[i]
                w, theta = _log3_batch(tgt_axT[i][active] @ Rf)
                too_far |= theta > _BATCH_MAX_ANGLE_RAD
                r[:, rows] = axis_length_m * w
                J[:, rows] = (axis_length_m * _jlog3_batch(w, theta) @ np.swapaxes(Rf, -1, -2)) @ A[c]
        JT = np.swapaxes(J, -1, -2)
        if it <= _BATCH_NEW_HESSIAN_ITERATIONS:  # afterwards the chord step: same fixed point Jᵀ W r = 0
            Jw = sqrt_w[:, None] * J
            H_inv = np.linalg.inv(np.swapaxes(Jw, -1, -2) @ Jw + eye)
        elif it > 1:
            H_inv = H_inv[keep]
        dq = -(H_inv @ (JT @ (weight * r)[:, :, None]))[:, :, 0]
        q[active] = _integrate_batch(tree, qa, dq)
        done = (np.linalg.norm(dq, axis=1) < tol) & ~too_far
        iters[active] = it
        res_m[active], res_rad[active] = _residual_rms(r, valid[active], is_pt, axis_length_m)
        conv[active[done]] = True
        Q[active[done]] = q[active[done]]
        eligible[active[too_far]] = False
        keep = ~done & ~too_far
        active = active[keep]
    return np.flatnonzero(~eligible | ~conv)


# ----------------------------------------------------------------- independent coordinates

def independent_coordinates(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """Thesis independent coordinates z (Section 4.3.2) of a configuration history.

    Returns
    -------
    ndarray, shape (n_frames, 3 + 3·n_segments)
        Root-joint position (m), then the absolute angles (α, β, γ) of every segment in joint
        order (rad, ``S = Sγ·Sβ·Sα``, Eq. 3.18), unwrapped in time.
    """
    q = np.atleast_2d(q)
    nseg = model.njoints - 1
    tree = _tree(model)
    if tree is not None:  # forward kinematics of all frames at once (array operations)
        R, _ = _joint_placements_batch(tree, q)
        z = np.concatenate([q[:, :3], angles_from_rotation(R).reshape(len(q), 3 * nseg)], axis=1)
        z[:, 3:] = np.unwrap(z[:, 3:], axis=0)
        return z
    data = model.createData()
    z = np.zeros((len(q), 3 + 3 * nseg))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        z[k, :3] = data.oMi[1].translation
        for j in range(1, model.njoints):
            z[k, 3 * j:3 * j + 3] = angles_from_rotation(data.oMi[j].rotation)
    z[:, 3:] = np.unwrap(z[:, 3:], axis=0)
    return z


def _angle_rates_to_omega(ang: np.ndarray, dang: np.ndarray, ddang: np.ndarray, h: float = 1e-6):
    """World angular velocity and acceleration of each segment from (α, β, γ) and rates:
    ω = T θ̇ (Eq. 3.92–3.93), ω̇ = T θ̈ + (dT/dθ · θ̇) θ̇ (directional derivative of T by a
    central difference in angle space, error O(h²))."""
    T = angular_velocity_map(*np.moveaxis(ang, -1, 0))
    Tp = angular_velocity_map(*np.moveaxis(ang + h * dang, -1, 0))
    Tm = angular_velocity_map(*np.moveaxis(ang - h * dang, -1, 0))
    Tdot = (Tp - Tm) / (2 * h)
    omega = np.einsum("...ij,...j->...i", T, dang)
    omega_dot = np.einsum("...ij,...j->...i", T, ddang) + np.einsum("...ij,...j->...i", Tdot, dang)
    return omega, omega_dot


def state_from_independent(
    model: pin.Model, z: np.ndarray, zd: np.ndarray, zdd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinocchio (q, v, a) from the independent coordinates and their time derivatives.

    For the free-flyer root (body-frame velocity convention of Pinocchio):
    ``v = [Rᵀṗ, Rᵀω]``, ``a = [Rᵀp̈ − (Rᵀω) × (Rᵀṗ), Rᵀω̇]``. For a spherical joint between
    parent p and child c (identity joint placements): ``v = R_cᵀ(ω_c − ω_p)`` and
    ``a = R_cᵀ(ω̇_c − ω̇_p + ω_c × ω_p)`` — the time derivative of ``v`` in the child frame.

    Parameters
    ----------
    z, zd, zdd : ndarray, shape (n_frames, 3 + 3·n_segments)

    Returns
    -------
    q : (n_frames, nq), v : (n_frames, nv), a : (n_frames, nv)
    """
    z, zd, zdd = (np.atleast_2d(x) for x in (z, zd, zdd))
    n = len(z)
    nseg = model.njoints - 1
    ang = z[:, 3:].reshape(n, nseg, 3)
    R = rotation_from_angles(*np.moveaxis(ang, -1, 0))  # (n, nseg, 3, 3)
    om, omd = _angle_rates_to_omega(ang, zd[:, 3:].reshape(n, nseg, 3), zdd[:, 3:].reshape(n, nseg, 3))
    q = np.zeros((n, model.nq))
    v = np.zeros((n, model.nv))
    a = np.zeros((n, model.nv))
    for j in range(1, model.njoints):
        jm = model.joints[j]
        iq, iv = jm.idx_q, jm.idx_v
        c = j - 1
        p = model.parents[j] - 1
        Rc = R[:, c]
        if jm.nq == 7:
            q[:, iq:iq + 3] = z[:, :3]
            q[:, iq + 3:iq + 7] = _rotation_to_quaternion(Rc)
            vl = np.einsum("nji,nj->ni", Rc, zd[:, :3])
            wl = np.einsum("nji,nj->ni", Rc, om[:, c])
            v[:, iv:iv + 3] = vl
            v[:, iv + 3:iv + 6] = wl
            a[:, iv:iv + 3] = np.einsum("nji,nj->ni", Rc, zdd[:, :3]) - np.cross(wl, vl)
            a[:, iv + 3:iv + 6] = np.einsum("nji,nj->ni", Rc, omd[:, c])
        elif jm.nq == 4:
            Rp = R[:, p] if p >= 0 else np.broadcast_to(np.eye(3), Rc.shape)
            Rrel = np.einsum("nji,njk->nik", Rp, Rc)
            q[:, iq:iq + 4] = _rotation_to_quaternion(Rrel)
            wp = om[:, p] if p >= 0 else 0.0
            wpd = omd[:, p] if p >= 0 else 0.0
            v[:, iv:iv + 3] = np.einsum("nji,nj->ni", Rc, om[:, c] - wp)
            a[:, iv:iv + 3] = np.einsum("nji,nj->ni", Rc, omd[:, c] - wpd + np.cross(om[:, c], wp))
        else:
            raise ValueError(f"joint {model.names[j]!r} ({jm.shortname()}) is not free-flyer or spherical")
    return q, v, a
