"""Uncertainty of the sagittal inverse dynamics: BSP, kinematic-consistency weights, force plates.

The thesis's Chapter 5 on our trial. Conventions are those of :mod:`gaitlib` (lab X forward,
Y left, Z up; SI units); everything here lives in the sagittal X–Z plane.

Model (thesis Section 5.1 on the trial 2D model: trunk = pelvis + HAT, thighs, shanks, feet)
    Eight points: ``hip`` (mid-point of the two hip centres), ``ctj`` (trunk top, mid C7–JN),
    knees, ankles and forefoot points (mid MT2–MT5) of both sides; seven segments
    :data:`SEGMENTS` given by (proximal, distal) points.  Each segment has a frame with origin
    at its (anatomical) proximal point whose axes are lab-aligned in the reference posture;
    in that posture trunk, thighs and shanks are vertical and the foot lies flat (its
    ankle→forefoot vector then points at the angle ``foot_offset_rad`` measured from +Z
    towards +X, found from the HBM2 foot frame).  ``φ(v) = atan2(v_x, v_z)``; a segment's
    absolute angle is ``θ = φ(distal − proximal) − φ(reference direction)``, the rotation
    about +Y of Pinocchio's ``JointModelRY``.
Independent coordinates (Section 5.1)
    Per single-support period, ``z = [x_a, z_a, θ_foot, φ_ankle, φ_knee, φ_hip, φ_hip',
    φ_knee', φ_ankle']``: stance-ankle position, absolute stance-foot angle and the relative
    angles up the stance leg and down the swing leg.  This is Pinocchio's ``q`` for the
    *stance-rooted* model (:func:`build_stance_model`): root ``PX·PZ·RY`` at the stance ankle
    carrying the stance foot, then stance shank, thigh, trunk, swing thigh, shank and foot.
    The root's generalised force is the ground wrench on the stance foot at the ankle —
    ``(F_x, F_z, M_y)``, the thesis's root multipliers.
Joint torques M1–M6 (thesis Fig. 5.1)
    M1, M2, M3 = stance ankle, knee, hip; M4, M5, M6 = swing hip, knee, ankle.  Each is the
    moment about +Y (lab left) exerted by the anatomically proximal segment on the distal one
    (thigh on shank at the knee, …), on both legs; for the reversed stance chain this is the
    negative of Pinocchio's ``τ``.
Error statistics
    RMSE and NRMSE (Eq. (5.3)–(5.4)) over *all* 1 ms instants of all single-support periods
    pooled; NRMSE divides by the range of the pooled non-perturbed torque (in %).

Studies
    :func:`bsp_study` (Section 5.4.1), :func:`weights_study` (5.4.2), :func:`force_plate_study`
    (5.4.3).  Mass, COM and inertia perturbations are propagated exactly with Pinocchio's
    joint-torque regressor (``τ = Y π``, linear in the dynamic parameters π);
    length perturbations move the joints and are re-evaluated by RNEA, sample by sample,
    through an executor (``concurrent.futures`` interface).

References
----------
Thesis Chapter 5, Eqs. (5.1)–(5.4); Appendix C (Bézier curves); Eq. (4.2).
Atkeson, C. G., An, C. H. & Hollerbach, J. M. (1986). Estimation of inertial parameters of
manipulator loads and links. Int. J. Robot. Res. 5(3), 101–119 (the regressor).
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from gaitlib.body.anthropometry import TRIAL_2D_RULES, bsp_2d_from_3d, bsp_trial, trial_geometry
from gaitlib.io.trial import GaitEvent, Trial
from gaitlib.protocols.joint_centres import JointCentres, joint_centres
from gaitlib.protocols.markersets import load_markerset
from gaitlib.motion.signal import BezierCurve, fit_bezier_tolerance, lowpass, ssa_filter

__all__ = [
    "POINTS", "SEGMENTS", "TORQUES", "STANCE_TORQUES", "SWING_TORQUES", "FAMILIES", "VARIANT_FAMILIES", "LEVELS_PCT",
    "FORCE_PLATE_ERRORS", "COORDINATES",
    "InProcessExecutor", "ConsistencyError",
    "SagittalBody", "SingleSupport", "PeriodMotion", "IDAResult", "SagittalStudy",
    "BSPStudyResult",
    "reference_vs_3d",
    "sagittal_points", "mean_segment_lengths", "point_weights", "project_consistent",
    "trial_sagittal_body", "segment_angles", "single_support_periods", "period_motions",
    "build_stance_model", "build_hip_model", "stance_ida", "prepare_study",
    "draw_errors", "perturb_body", "dynamic_parameters", "error_statistics",
    "bsp_study", "bsp_study_all", "first_order_rmse", "brute_force_torques", "regressor_torques",
    "weights_study", "refit_noise_floor", "reference_vs_plates", "force_plate_study", "envelope", "thesis_tables", "bsp_table_rows",
    "results_dict", "thesis_bsp_summary",
]

#: Points of the sagittal model, in the order of the coordinate arrays ``(n_frames, 8, 2)``.
POINTS = ("hip", "ctj", "knee_r", "ankle_r", "mtp_r", "knee_l", "ankle_l", "mtp_l")
#: Segments (name, proximal point, distal point).
SEGMENTS = (("trunk", "hip", "ctj"), ("thigh_r", "hip", "knee_r"), ("shank_r", "knee_r", "ankle_r"),
            ("foot_r", "ankle_r", "mtp_r"), ("thigh_l", "hip", "knee_l"), ("shank_l", "knee_l", "ankle_l"),
            ("foot_l", "ankle_l", "mtp_l"))
SEGMENT_NAMES = tuple(s[0] for s in SEGMENTS)
TORQUES = ("M1", "M2", "M3", "M4", "M5", "M6")
STANCE_TORQUES = TORQUES[:3]
SWING_TORQUES = TORQUES[3:]
#: Names of the independent coordinates z (Section 5.1), in Pinocchio ``q`` order.
COORDINATES = ("x_ankle", "z_ankle", "theta_foot", "phi_ankle", "phi_knee", "phi_hip",
               "phi_hip_swing", "phi_knee_swing", "phi_ankle_swing")
FAMILIES = ("mass", "length", "com_x", "com_z", "inertia")
#: Variant families: name → the family whose random draws they share. ``length_inertial_only``
#: is the reading of the length family under which the thesis's numbers fall (a length error
#: moves only the COM, in proportion, and the inertia, ∝ L²; joints and motion unchanged).
VARIANT_FAMILIES = {"length_inertial_only": "length"}
LEVELS_PCT = (5, 10, 15)
#: Force-plate errors of Section 5.4.3: 0.2 % and 2 % of a full-scale output of 500 N (F_x),
#: 2500 N (F_z) and 500 N·m (M_y).
FORCE_PLATE_ERRORS = {"Fx": {"0.2": 1.0, "2": 10.0}, "Fz": {"0.2": 5.0, "2": 50.0}, "My": {"0.2": 1.0, "2": 10.0}}

_G = 9.81
_PI_ = {"trunk": 0.0, "thigh": math.pi, "shank": math.pi}  # φ of the reference direction
_HEIGHT_SEGMENTS = ("trunk", "thigh_r", "shank_r", "thigh_l", "shank_l")
#: Sign taking Pinocchio's τ of the stance-rooted joints (ankle, knee, hip, hip', knee', ankle')
#: to M1…M6.
_STANCE_SIGN = np.array([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])


class ConsistencyError(RuntimeError):
    """The weighted projection onto the rigid-body constraints (Eq. (5.1)) did not converge."""


class InProcessExecutor(cf.Executor):
    """A ``concurrent.futures.Executor`` that runs each task at once in the calling process.

    The default executor of the studies: deterministic and free of pickling; pass a
    ``ProcessPoolExecutor`` to spread brute-force evaluations over cores.
    """

    def submit(self, fn, /, *args, **kwargs):  # noqa: D102
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
            fut.set_exception(exc)
        return fut


# ------------------------------------------------------------------------------ kinematics
def _phi(v: np.ndarray) -> np.ndarray:
    """Angle of sagittal vectors ``(..., 2)`` = (X, Z) from +Z towards +X [rad]."""
    return np.arctan2(v[..., 0], v[..., 1])


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def sagittal_points(centres: JointCentres) -> np.ndarray:
    """The eight points of :data:`POINTS` as sagittal (X, Z) coordinates, ``(n_frames, 8, 2)`` [m].

    ``hip`` is the mid-point of the HBM2 hip centres J2 and J3 (the 2D model has one hip
    point); the others are J4, J12–J14 (right) and J15–J17 (left).
    """
    j = {k: centres.joint(k)[:, [0, 2]] for k in ("J2", "J3", "J4", "J12", "J13", "J14", "J15", "J16", "J17")}
    return np.stack([0.5 * (j["J2"] + j["J3"]), j["J4"], j["J12"], j["J13"], j["J14"],
                     j["J15"], j["J16"], j["J17"]], axis=1)


def _segment_vectors(points: np.ndarray) -> np.ndarray:
    idx = {p: i for i, p in enumerate(POINTS)}
    return np.stack([points[..., idx[d], :] - points[..., idx[p], :] for _, p, d in SEGMENTS], axis=-2)


def mean_segment_lengths(points: np.ndarray) -> np.ndarray:
    """Mean proximal–distal distance of each segment over the frames, shape (7,) [m]."""
    return np.linalg.norm(_segment_vectors(points), axis=-1).mean(axis=0)


def point_weights(kind: Literal["reference", "W1", "W2"] = "reference", *, stance: str | None = None) -> np.ndarray:
    """Diagonal of W in Eq. (5.1), one weight per point of :data:`POINTS` (both coordinates).

    ``"reference"``: thesis Section 5.1 — hip and ankles 10, knees 5, others (trunk top,
    forefoot points) 1.  ``"W1"``: identity.  ``"W2"`` (needs ``stance`` = ``"right"`` or
    ``"left"``): the points of the stance leg (hip, knee, ankle, forefoot) 10, the others 1.
    """
    if kind == "reference":
        return np.array([10.0 if p == "hip" or p.startswith("ankle") else 5.0 if p.startswith("knee") else 1.0
                         for p in POINTS])
    if kind == "W1":
        return np.ones(len(POINTS))
    if kind == "W2":
        if stance not in ("right", "left"):
            raise ValueError(f"point_weights('W2') needs stance='right' or 'left', got {stance!r}")
        s = stance[0]
        return np.array([10.0 if p == "hip" or p.endswith(f"_{s}") else 1.0 for p in POINTS])
    raise ValueError(f"unknown weighting {kind!r}: use 'reference', 'W1' or 'W2'")


def project_consistent(points: np.ndarray, lengths_m: np.ndarray, weights: np.ndarray, *,
                       tol: float = 1e-12, max_iter: int = 30) -> np.ndarray:
    """Kinematically consistent points nearest the measured ones, Eq. (5.1).

    ``min ½ (q − q⁰)ᵀ W (q − q⁰)`` subject to ``|r_d − r_p|² = L²`` for every segment, solved
    for all frames at once by Newton's method on the Lagrangian (sequential quadratic
    programming with the exact Hessian of the quadratic constraints; the KKT systems of all
    frames are one batched solve).  Converges quadratically from the measured points.

    Parameters
    ----------
    points : ndarray, shape (n_frames, 8, 2)
        Measured sagittal points q⁰ [m].
    lengths_m : ndarray, shape (7,)
        Segment lengths [m] (e.g. :func:`mean_segment_lengths`).
    weights : ndarray, shape (8,) or (n_frames, 8)
        Weight of each point (applied to both coordinates).

    Returns
    -------
    ndarray, shape (n_frames, 8, 2)

    Raises
    ------
    ConsistencyError
        If the Newton step is still above ``tol`` after ``max_iter`` iterations.
    """
    q0 = np.asarray(points, dtype=float).reshape(len(points), -1)
    n, nq = q0.shape
    w = np.broadcast_to(np.repeat(np.asarray(weights, float), 2, axis=-1), (n, nq))
    idx = {p: i for i, p in enumerate(POINTS)}
    pairs = [(idx[p], idx[d]) for _, p, d in SEGMENTS]
    m = len(pairs)
    L2 = np.asarray(lengths_m, float) ** 2
    q = q0.copy()
    lam = np.zeros((n, m))
    for _ in range(max_iter):
        jac = np.zeros((n, m, nq))
        phi = np.empty((n, m))
        hess = np.zeros((n, nq, nq))
        hess[:, np.arange(nq), np.arange(nq)] = w
        for k, (a, b) in enumerate(pairs):
            d = q[:, 2 * b:2 * b + 2] - q[:, 2 * a:2 * a + 2]
            phi[:, k] = (d**2).sum(axis=1) - L2[k]
            jac[:, k, 2 * b:2 * b + 2] = 2 * d
            jac[:, k, 2 * a:2 * a + 2] = -2 * d
            for i in range(2):
                lk = 2 * lam[:, k]
                hess[:, 2 * a + i, 2 * a + i] += lk
                hess[:, 2 * b + i, 2 * b + i] += lk
                hess[:, 2 * a + i, 2 * b + i] -= lk
                hess[:, 2 * b + i, 2 * a + i] -= lk
        kkt = np.zeros((n, nq + m, nq + m))
        kkt[:, :nq, :nq] = hess
        kkt[:, :nq, nq:] = jac.transpose(0, 2, 1)
        kkt[:, nq:, :nq] = jac
        grad = w * (q - q0) + np.einsum("nkq,nk->nq", jac, lam)
        rhs = -np.concatenate([grad, phi], axis=1)
        sol = np.linalg.solve(kkt, rhs[..., None])[..., 0]
        q += sol[:, :nq]
        lam += sol[:, nq:]
        step = np.abs(sol[:, :nq]).max()
        if step < tol:
            return q.reshape(points.shape)
    raise ConsistencyError(f"weighted projection (Eq. 5.1) did not converge in {max_iter} iterations "
                           f"(last max step {step:.3e} m > {tol:.1e} m)")


# ----------------------------------------------------------------------------------- body
@dataclass(frozen=True, eq=False)
class SagittalBody:
    """Inertial and geometric parameters of the seven sagittal segments (order :data:`SEGMENTS`).

    Attributes
    ----------
    lengths_m : ndarray, shape (7,)
        Proximal–distal distances (trunk: hip to trunk top) [m].
    mass_kg : ndarray, shape (7,)
    com_along_m, com_perp_m : ndarray, shape (7,)
        COM in the segment frame along the proximal→distal axis (thesis x'_G) and across it
        (z'_G, the axis turned by 90°) [m].
    inertia_kgm2 : ndarray, shape (7,)
        Moment of inertia about the COM, sagittal axis (thesis I'_y) [kg m²].
    foot_offset_rad : dict
        ``{"r": δ, "l": δ}``: φ of the ankle→forefoot vector with the foot flat.
    """

    lengths_m: np.ndarray
    mass_kg: np.ndarray
    com_along_m: np.ndarray
    com_perp_m: np.ndarray
    inertia_kgm2: np.ndarray
    foot_offset_rad: Mapping[str, float]

    def reference_phi(self) -> np.ndarray:
        """φ of each segment's proximal→distal direction in the reference posture, (7,)."""
        return np.array([self.foot_offset_rad[n[-1]] if n.startswith("foot") else _PI_[n.split("_")[0]]
                         for n in SEGMENT_NAMES])

    def com_local_m(self) -> np.ndarray:
        """COMs as 3-vectors in the (anatomical, lab-aligned) segment frames, (7, 3)."""
        ph = self.reference_phi()
        e = np.stack([np.sin(ph), np.cos(ph)], axis=1)
        nrm = np.stack([np.cos(ph), -np.sin(ph)], axis=1)
        c = self.com_along_m[:, None] * e + self.com_perp_m[:, None] * nrm
        return np.column_stack([c[:, 0], np.zeros(7), c[:, 1]])

    def distal_local_m(self) -> np.ndarray:
        """Distal points in the segment frames, (7, 3)."""
        ph = self.reference_phi()
        return np.column_stack([self.lengths_m * np.sin(ph), np.zeros(7), self.lengths_m * np.cos(ph)])

    @property
    def total_mass_kg(self) -> float:
        return float(self.mass_kg.sum())

    @property
    def height_proxy_m(self) -> float:
        """Trunk + mean (thigh + shank): the stature kept constant under length errors."""
        L = dict(zip(SEGMENT_NAMES, self.lengths_m))
        return float(L["trunk"] + 0.5 * (L["thigh_r"] + L["shank_r"] + L["thigh_l"] + L["shank_l"]))


def trial_sagittal_body(trial: Trial, centres: JointCentres, points: np.ndarray) -> SagittalBody:
    """Sagittal BSP of the trial subject, with segment lengths measured from ``points``.

    Masses, COMs and inertias: :func:`~gaitlib.body.anthropometry.bsp_trial` (de Leva 1996 with
    a parallel-axis HAT) for the subject's mass and height with thigh and shank lengths set to
    the measured means, merged to the sagittal model by ``bsp_2d_from_3d(…, TRIAL_2D_RULES)``.
    Trunk, thigh and shank COMs keep their distance from the proximal joint; the foot COM is
    rotated into the ankle→forefoot axis.  The foot offset δ is the mean over frames of
    φ(forefoot − ankle) − (sagittal angle of the HBM2 foot frame, heel → forefoot).
    """
    L = mean_segment_lengths(points)
    Ld = dict(zip(SEGMENT_NAMES, L))
    s = trial.subject
    leg = 0.5 * (s.leg_length_m["left"] + s.leg_length_m["right"]) if s.leg_length_m else None
    g = trial_geometry(s.height_m, leg_length_m=leg)
    g = replace(g, thigh_length_m=0.5 * (Ld["thigh_r"] + Ld["thigh_l"]),
                shank_length_m=0.5 * (Ld["shank_r"] + Ld["shank_l"]))
    bsp = bsp_2d_from_3d(bsp_trial(s.mass_kg, s.height_m, geometry=g), rules=TRIAL_2D_RULES)
    offsets = {}
    for side, seg_id, (a, f) in (("r", "RHF", (3, 4)), ("l", "LHF", (6, 7))):
        w_axis = centres.axes(seg_id)[:, [0, 2], 2]  # foot w axis (X, Z): φ(w) = foot angle
        offsets[side] = float(np.mean(_wrap(_phi(points[:, f] - points[:, a]) - _phi(w_axis))))
    body0 = SagittalBody(L, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7), offsets)
    ph = body0.reference_phi()
    e = np.stack([np.sin(ph), np.cos(ph)], axis=1)
    nrm = np.stack([np.cos(ph), -np.sin(ph)], axis=1)
    mass, along, perp, inertia = (np.empty(7) for _ in range(4))
    for k, name in enumerate(SEGMENT_NAMES):
        b = bsp[name]
        c = b.com_local_m[[0, 2]]
        mass[k], inertia[k] = b.mass_kg, b.inertia_principal_kgm2[1]
        along[k], perp[k] = c @ e[k], c @ nrm[k]
    return SagittalBody(L, mass, along, perp, inertia, offsets)


def segment_angles(body: SagittalBody, points: np.ndarray) -> np.ndarray:
    """Absolute segment angles θ (rotation about +Y from the reference posture), (n_frames, 7)."""
    return _wrap(_phi(_segment_vectors(points)) - body.reference_phi())


# ---------------------------------------------------------------------------- periods, motion
@dataclass(frozen=True)
class SingleSupport:
    """One single-support period: ``stance`` foot alone on the ground from the other foot's
    foot off (``start_s``) to its next foot strike (``end_s``)."""

    stance: str
    start_s: float
    end_s: float


def single_support_periods(events: Sequence[GaitEvent], *, t_range_s: tuple[float, float]) -> list[SingleSupport]:
    """All complete single-support periods inside ``t_range_s``, in time order."""
    out = []
    for swing in ("left", "right"):
        offs = sorted(e.time_s for e in events if e.side == swing and e.kind == "foot_off")
        strikes = sorted(e.time_s for e in events if e.side == swing and e.kind == "foot_strike")
        for t0 in offs:
            later = [t for t in strikes if t > t0]
            if later and t_range_s[0] <= t0 and later[0] <= t_range_s[1]:
                out.append(SingleSupport("right" if swing == "left" else "left", float(t0), float(later[0])))
    return sorted(out, key=lambda p: p.start_s)


@dataclass(frozen=True, eq=False)
class PeriodMotion:
    """Analytic (Bézier) motion of one single-support period on a 1 ms grid.

    Attributes
    ----------
    period : SingleSupport
    t_s : ndarray, shape (n,)
    q, v, a : ndarray, shape (n, 9)
        Stance-rooted Pinocchio coordinates (:data:`COORDINATES`) and their derivatives.
    curves : tuple of BezierCurve
        One per coordinate.
    """

    period: SingleSupport
    t_s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    curves: tuple[BezierCurve, ...]

    @property
    def orders(self) -> tuple[int, ...]:
        return tuple(c.order for c in self.curves)


def _stance_coordinates(theta: np.ndarray, points: np.ndarray, stance: str) -> np.ndarray:
    """z (n_frames, 9) for one stance side from absolute angles and points."""
    th = dict(zip(SEGMENT_NAMES, theta.T))
    s, w = stance[0], "l" if stance == "right" else "r"
    ankle = points[:, POINTS.index(f"ankle_{s}")]
    chain = [th[f"foot_{s}"], th[f"shank_{s}"], th[f"thigh_{s}"], th["trunk"],
             th[f"thigh_{w}"], th[f"shank_{w}"], th[f"foot_{w}"]]
    rel = [chain[0]] + [_wrap(b - a) for a, b in zip(chain[:-1], chain[1:])]
    return np.column_stack([ankle[:, 0], ankle[:, 1], *rel])


def period_motions(body: SagittalBody, t_s: np.ndarray, points: np.ndarray, periods: Sequence[SingleSupport], *,
                   dt_s: float = 1e-3, tol_rad: float = 1e-4, tol_m: float = 1e-4,
                   max_order: int = 40, margin_s: float = 0.10, ssa_window: int | None = 10) -> list[PeriodMotion]:
    """Bézier motion of every period (thesis Section 5.1, Appendix C).

    The independent coordinates of each period are computed at the marker frames from the
    consistent ``points``, SSA-filtered again over the whole trial (window ``ssa_window``,
    2 components, 3 passes; ``None`` to skip) to remove the frame-to-frame jitter of the
    consistency projection, as thesis Section 4.3.2 does before differentiating, interpolated to a ``dt_s`` grid by a not-a-knot cubic spline
    through the frames, and fitted on that grid by the lowest-degree least-squares Bézier
    curve with RMSE ≤ ``tol_rad`` (angles) or ``tol_m`` (ankle position), Eq. (C.2).
    Velocities and accelerations are the Bézier derivatives (Eq. (C.6)).

    Each curve is fitted on the period widened by ``margin_s`` at both ends and evaluated on
    the period only: the end-point accelerations of a least-squares polynomial are poorly
    determined (with ``margin_s = 0`` they reach several times the mid-period values, and
    the driven IDA turns them into ground reactions of kilonewtons).  A 50 ms margin is not
    enough either: at the start of single support it left a horizontal-force error of up to
    70 N, i.e. stance-ankle moments of −116 N·m where the plates give about −5 N·m
    (:func:`reference_vs_plates`), and peaks of 175 N·m at the end; with the default 100 ms
    the largest moment error about the stance ankle drops from 109 to 44 N·m, close to what a
    cubic spline through the same coordinates gives (no end effects, 29 N·m).
    """
    theta = segment_angles(body, points)
    by_stance = {}
    for stance in {p.stance for p in periods}:
        z = _stance_coordinates(theta, points, stance)
        z[:, 2:] = np.unwrap(z[:, 2:], axis=0)
        by_stance[stance] = ssa_filter(z, window=ssa_window).filtered if ssa_window else z
    out = []
    for p in periods:
        z = by_stance[p.stance]
        n_steps = int(round((p.end_s - p.start_s) / dt_s))
        n_margin = int(round(margin_s / dt_s))
        fit_grid = p.start_s + dt_s * np.arange(-n_margin, n_steps + n_margin + 1)
        grid = fit_grid[n_margin:len(fit_grid) - n_margin]
        inside = (t_s >= p.start_s - margin_s - 0.1) & (t_s <= p.end_s + margin_s + 0.1)
        dense = CubicSpline(t_s[inside], z[inside], axis=0)(fit_grid)
        curves = tuple(fit_bezier_tolerance(fit_grid, dense[:, k], rmse_tolerance=tol_m if k < 2 else tol_rad,
                                            min_order=2, max_order=max_order) for k in range(9))
        q = np.column_stack([c.position(grid) for c in curves])
        v = np.column_stack([c.velocity(grid) for c in curves])
        a = np.column_stack([c.acceleration(grid) for c in curves])
        out.append(PeriodMotion(p, grid, q, v, a, curves))
    return out


# --------------------------------------------------------------------------------- models
def _root_joint() -> pin.JointModel:
    jm = pin.JointModelComposite()
    for j in (pin.JointModelPX(), pin.JointModelPZ(), pin.JointModelRY()):
        jm.addJoint(j)
    return jm


def _inertia(m: float, c: np.ndarray, i_y: float) -> pin.Inertia:
    return pin.Inertia(float(m), np.asarray(c, float), np.diag([i_y, i_y, i_y]))


def _chain(stance: str) -> tuple[str, ...]:
    s, w = stance[0], "l" if stance == "right" else "r"
    return (f"foot_{s}", f"shank_{s}", f"thigh_{s}", "trunk", f"thigh_{w}", f"shank_{w}", f"foot_{w}")


def _stance_bodies(body: SagittalBody, stance: str) -> tuple[list[tuple[str, np.ndarray]], np.ndarray, np.ndarray, np.ndarray]:
    """Joints (name, placement) and bodies (mass (7,), COM (7, 3), I'_y (7,)) of the
    stance-rooted model, in joint order."""
    if stance not in ("right", "left"):
        raise ValueError(f"stance must be 'right' or 'left', got {stance!r}")
    k = {n: i for i, n in enumerate(SEGMENT_NAMES)}
    com, dist = body.com_local_m(), body.distal_local_m()
    f, sh, th, tr, thw, shw, fw = (k[n] for n in _chain(stance))
    joints = [("ankle_s", np.zeros(3)), ("knee_s", -dist[sh]), ("hip_s", -dist[th]),
              ("hip_w", np.zeros(3)), ("knee_w", dist[thw]), ("ankle_w", dist[shw])]
    order = [f, sh, th, tr, thw, shw, fw]
    coms = np.stack([com[f], com[sh] - dist[sh], com[th] - dist[th], com[tr], com[thw], com[shw], com[fw]])
    return joints, body.mass_kg[order], coms, body.inertia_kgm2[order]


def build_stance_model(body: SagittalBody, stance: str) -> pin.Model:
    """Stance-rooted sagittal model (``nv = 9``; joint order :data:`COORDINATES`).

    Root ``PX·PZ·RY`` at the stance ankle carrying the stance foot; RY joints ``ankle_s`` (foot
    → shank), ``knee_s`` (shank → thigh), ``hip_s`` (thigh → trunk), ``hip_w``, ``knee_w``,
    ``ankle_w`` down the swing leg.  Every body frame is lab-aligned in the reference posture;
    reversed stance segments have their origin at the anatomically distal joint.
    """
    joints, m, c, I = _stance_bodies(body, stance)
    model = pin.Model()
    model.name = f"sagittal_stance_{stance}"
    parent = model.addJoint(0, _root_joint(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(parent, _inertia(m[0], c[0], I[0]), pin.SE3.Identity())
    for i, (jname, place) in enumerate(joints, start=1):
        parent = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), place), jname)
        model.appendBodyToJoint(parent, _inertia(m[i], c[i], I[i]), pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -_G]), np.zeros(3))
    return model


def build_hip_model(body: SagittalBody, stance: str) -> pin.Model:
    """Hip-rooted sagittal model for bottom-up (force-plate) inverse dynamics, ``nv = 9``.

    Root ``PX·PZ·RY`` at the hip carrying the trunk; then ``hip_s``, ``knee_s``, ``ankle_s``
    down the stance leg and ``hip_w``, ``knee_w``, ``ankle_w`` down the swing leg, all in the
    anatomical direction, so RNEA with the ground wrench on the stance foot computes the
    stance-leg torques from the ground up (Newton–Euler from the foot, Section 5.2).
    """
    if stance not in ("right", "left"):
        raise ValueError(f"stance must be 'right' or 'left', got {stance!r}")
    k = {n: i for i, n in enumerate(SEGMENT_NAMES)}
    com, dist = body.com_local_m(), body.distal_local_m()
    m, I = body.mass_kg, body.inertia_kgm2
    s, w = stance[0], "l" if stance == "right" else "r"
    model = pin.Model()
    model.name = f"sagittal_hip_{stance}"
    root = model.addJoint(0, _root_joint(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(root, _inertia(m[k["trunk"]], com[k["trunk"]], I[k["trunk"]]), pin.SE3.Identity())
    for tag, side in (("s", s), ("w", w)):
        parent, place = root, np.zeros(3)
        for jname, seg in (("hip", f"thigh_{side}"), ("knee", f"shank_{side}"), ("ankle", f"foot_{side}")):
            i = k[seg]
            parent = model.addJoint(parent, pin.JointModelRY(), pin.SE3(np.eye(3), place), f"{jname}_{tag}")
            model.appendBodyToJoint(parent, _inertia(m[i], com[i], I[i]), pin.SE3.Identity())
            place = dist[i]
    model.gravity = pin.Motion(np.array([0.0, 0.0, -_G]), np.zeros(3))
    return model


def stance_ida(model: pin.Model, motion: PeriodMotion) -> np.ndarray:
    """RNEA of one period on the stance-rooted model: ``τ`` (n, 9) = [F_x, F_z, M_y, joints…]."""
    data = model.createData()
    out = np.empty_like(motion.q)
    for i in range(len(motion.q)):
        out[i] = pin.rnea(model, data, motion.q[i], motion.v[i], motion.a[i])
    return out


@dataclass(frozen=True, eq=False)
class IDAResult:
    """Pooled IDA over all periods.

    Attributes
    ----------
    torques_Nm : ndarray, shape (n, 6)
        M1…M6 (module docstring).
    ground_wrench : ndarray, shape (n, 3)
        ``(F_x [N], F_z [N], M_y [N·m])`` by the ground on the stance foot, moment about the
        stance ankle.
    period_index : ndarray, shape (n,)
    """

    torques_Nm: np.ndarray
    ground_wrench: np.ndarray
    period_index: np.ndarray


def _ida(body: SagittalBody, motions: Sequence[PeriodMotion]) -> IDAResult:
    models = {s: build_stance_model(body, s) for s in ("right", "left")}
    taus = [stance_ida(models[m.period.stance], m) for m in motions]
    tau = np.concatenate(taus)
    idx = np.concatenate([np.full(len(t), i) for i, t in enumerate(taus)])
    return IDAResult(tau[:, 3:] * _STANCE_SIGN, tau[:, :3].copy(), idx)


# ---------------------------------------------------------------------------------- study
@dataclass(frozen=True, eq=False)
class SagittalStudy:
    """Everything the three studies share (picklable: no Pinocchio objects).

    Attributes
    ----------
    t_s : ndarray, shape (n_frames,)
        Marker frame times.
    raw_points : ndarray, shape (n_frames, 8, 2)
        SSA-filtered sagittal points before consistency.
    points : ndarray, shape (n_frames, 8, 2)
        Consistent points (reference weights).
    body : SagittalBody
    periods : list of SingleSupport
    motions : list of PeriodMotion
    reference : IDAResult
    """

    t_s: np.ndarray
    raw_points: np.ndarray
    points: np.ndarray
    body: SagittalBody
    periods: list[SingleSupport]
    motions: list[PeriodMotion]
    reference: IDAResult
    bezier_tolerance: tuple[float, float] = (1e-4, 1e-4)
    bezier_margin_s: float = 0.10

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_regressor_cache", None)  # large and cheap to rebuild; keep pickles small
        return state

    @property
    def n_instants(self) -> int:
        return len(self.reference.torques_Nm)

    @property
    def torque_range_Nm(self) -> np.ndarray:
        """Range (max − min) of each pooled reference torque, (6,)."""
        t = self.reference.torques_Nm
        return t.max(axis=0) - t.min(axis=0)

    def consistent(self, weights: Literal["reference", "W1", "W2"]) -> np.ndarray:
        """Consistent points with another weighting (W2 changes with the stance side: every
        frame is projected with the weights of the stance leg of the nearest period)."""
        L = self.body.lengths_m
        if weights != "W2":
            return project_consistent(self.raw_points, L, point_weights(weights))
        # each frame takes the stance leg of the nearest single-support period, so the weights
        # switch in the middle of each double support, outside the Bézier fitting windows
        t = self.t_s[:, None]
        dist = np.maximum(np.maximum(np.array([p.start_s for p in self.periods]) - t, 0.0),
                          t - np.array([p.end_s for p in self.periods]))
        nearest = dist.argmin(axis=1)
        w = np.stack([point_weights("W2", stance=self.periods[i].stance) for i in nearest])
        return project_consistent(self.raw_points, L, w)


def prepare_study(trial: Trial, *, smoothing: Literal["ssa", "lowpass"] = "ssa", cutoff_hz: float = 6.0,
                  ssa_window: int = 10, dt_s: float = 1e-3, tol_rad: float = 1e-4,
                  tol_m: float = 1e-4, margin_s: float = 0.10) -> SagittalStudy:
    """Reference motion and IDA of the trial (thesis Sections 5.1–5.2).

    HBM2 joint centres → sagittal points → smoothing (default the thesis's SSA filter,
    Section 4.3.1: window ``ssa_window``, 2 components, 3 passes; or a 4th-order zero-lag
    Butterworth at ``cutoff_hz``) → weighted consistency with the mean lengths
    (Eq. (5.1), reference weights) → independent coordinates → Bézier curves on a 1 ms grid
    per single-support period → stance-rooted RNEA.
    """
    ms = load_markerset("hbm2")
    centres = joint_centres(ms, trial.markers([m.label for m in ms.markers.values()]))
    pts2d = sagittal_points(centres)
    if smoothing == "lowpass":
        raw = lowpass(pts2d, cutoff_hz, trial.marker_rate_hz)
    elif smoothing == "ssa":
        raw = ssa_filter(pts2d, window=ssa_window).filtered
    else:
        raise ValueError(f"smoothing={smoothing!r}: use 'lowpass' or 'ssa'")
    t = trial.time_s
    body = trial_sagittal_body(trial, centres, raw)
    pts = project_consistent(raw, body.lengths_m, point_weights("reference"))
    # the stored foot offs come ~25 ms before the plate unloads: a "single support" starting
    # there still has the other foot loaded, which the stance-rooted IDA would put on the
    # stance ankle (a transient of up to −90 N·m); use the plates' threshold crossings
    from gaitlib.motion.events import refine_events_with_plates

    events = refine_events_with_plates(trial) if trial.plates else trial.events
    periods = single_support_periods(events, t_range_s=(t[0] + 0.1, t[-1] - 0.1))
    motions = period_motions(body, t, pts, periods, dt_s=dt_s, tol_rad=tol_rad, tol_m=tol_m, margin_s=margin_s)
    return SagittalStudy(t, raw, pts, body, periods, motions, _ida(body, motions), (tol_rad, tol_m), margin_s)


def error_statistics(reference_Nm: np.ndarray, perturbed_Nm: np.ndarray, range_Nm: np.ndarray) -> dict[str, np.ndarray]:
    """RMSE (Eq. (5.3)) and NRMSE (Eq. (5.4), %) of perturbed torques over the instants.

    Parameters
    ----------
    reference_Nm : ndarray, shape (n, 6)
    perturbed_Nm : ndarray, shape (..., n, 6)
    range_Nm : ndarray, shape (6,)

    Returns
    -------
    dict
        ``"rmse"`` and ``"nrmse"``, shape (..., 6).
    """
    rmse = np.sqrt(np.mean((np.asarray(perturbed_Nm) - reference_Nm) ** 2, axis=-2))
    return {"rmse": rmse, "nrmse": 100.0 * rmse / range_Nm}


# ------------------------------------------------------------------------ BSP perturbation
def draw_errors(family: str, level_pct: float, n_samples: int, *, seed: int = 0) -> np.ndarray:
    """Relative errors ε ~ N(0, σ²), 3σ = ``level_pct`` %, one per segment, (n_samples, 7).

    The generator is ``np.random.default_rng([seed, family index, level])``, so every
    (family, level) has its own reproducible stream whatever order they are run in; a
    variant family (:data:`VARIANT_FAMILIES`) draws the same errors as its parent.
    """
    family = VARIANT_FAMILIES.get(family, family)
    if family not in FAMILIES:
        raise ValueError(f"unknown BSP family {family!r}; use one of {FAMILIES} or {tuple(VARIANT_FAMILIES)}")
    rng = np.random.default_rng([seed, FAMILIES.index(family), int(round(10 * level_pct))])
    return rng.normal(0.0, level_pct / 300.0, size=(n_samples, len(SEGMENTS)))


def perturb_body(body: SagittalBody, family: str, eps: np.ndarray) -> SagittalBody:
    """Body with every segment's ``family`` parameter multiplied by ``1 + ε`` (Section 5.4.1).

    ``mass``: masses renormalised so the total is unchanged.  ``length``: lengths renormalised
    so that :attr:`SagittalBody.height_proxy_m` is unchanged (feet are not part of it); the
    COM keeps its position *as a fraction of the length* and the inertia is unchanged.
    ``com_x`` / ``com_z``: COM along / across the segment axis.  ``inertia``: I'_y.
    ``length_inertial_only``: the same renormalised length errors, but the segment lengths
    (and so the joints and the motion) are kept; only the COM position scales with the
    length and the inertia with its square (Section 5.4.1 read as a BSP-only perturbation,
    the reading that reproduces the thesis's Table 5.1 length row).

    Parameters
    ----------
    eps : ndarray, shape (7,)
    """
    f = 1.0 + np.asarray(eps, float)
    if family == "mass":
        m = body.mass_kg * f
        return replace(body, mass_kg=m * body.total_mass_kg / m.sum())
    if family in ("length", "length_inertial_only"):
        L = body.lengths_m * f
        h = np.array([n in _HEIGHT_SEGMENTS for n in SEGMENT_NAMES])
        probe = replace(body, lengths_m=L)
        L = np.where(h, L * body.height_proxy_m / probe.height_proxy_m, L)
        r = L / body.lengths_m
        if family == "length_inertial_only":
            return replace(body, com_along_m=body.com_along_m * r, com_perp_m=body.com_perp_m * r,
                           inertia_kgm2=body.inertia_kgm2 * r**2)
        return replace(body, lengths_m=L, com_along_m=body.com_along_m * r, com_perp_m=body.com_perp_m * r)
    if family == "com_x":
        return replace(body, com_along_m=body.com_along_m * f)
    if family == "com_z":
        return replace(body, com_perp_m=body.com_perp_m * f)
    if family == "inertia":
        return replace(body, inertia_kgm2=body.inertia_kgm2 * f)
    raise ValueError(f"unknown BSP family {family!r}; use one of {FAMILIES}")


def dynamic_parameters(body: SagittalBody, stance: str) -> np.ndarray:
    """π (70,) of the stance-rooted model: ``model.inertias[i].toDynamicParameters()``
    stacked over the seven bodies (mass, first moments, inertia about the joint frame), in
    Pinocchio's order ``[m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]``.

    Computed directly (parallel-axis theorem, ``I_O = I_G + m (|c|² 1 − c cᵀ)``) — the same
    numbers as ``model.inertias[i].toDynamicParameters()`` without building the model.
    """
    _, m, c, iy = _stance_bodies(body, stance)
    cc = (c**2).sum(axis=1)
    ixx = iy + m * (cc - c[:, 0] ** 2)
    iyy = iy + m * (cc - c[:, 1] ** 2)
    izz = iy + m * (cc - c[:, 2] ** 2)
    ixy, ixz, iyz = -m * c[:, 0] * c[:, 1], -m * c[:, 0] * c[:, 2], -m * c[:, 1] * c[:, 2]
    return np.column_stack([m, m * c[:, 0], m * c[:, 1], m * c[:, 2], ixx, ixy, iyy, ixz, iyz, izz]).ravel()


def _regressors(study: SagittalStudy) -> dict[str, np.ndarray]:
    """Joint-torque regressor rows of the six joints stacked over the instants of each stance
    side, ``(n_side * 6, 70)``, already signed to M1…M6."""
    cache = getattr(study, "_regressor_cache", None)
    if cache is not None:
        return cache
    out = {}
    for side in ("right", "left"):
        model = build_stance_model(study.body, side)
        data = model.createData()
        rows = []
        for mo in study.motions:
            if mo.period.stance != side:
                continue
            for i in range(len(mo.q)):
                y = pin.computeJointTorqueRegressor(model, data, mo.q[i], mo.v[i], mo.a[i])
                rows.append(y[3:] * _STANCE_SIGN[:, None])
        out[side] = np.concatenate(rows) if rows else np.zeros((0, 70))
    object.__setattr__(study, "_regressor_cache", out)
    return out


def _side_masks(study: SagittalStudy) -> dict[str, np.ndarray]:
    stance = np.array([study.motions[i].period.stance for i in study.reference.period_index])
    return {s: stance == s for s in ("right", "left")}


def regressor_torques(study: SagittalStudy, bodies: Sequence[SagittalBody]) -> np.ndarray:
    """M1…M6 of perturbed bodies (mass/COM/inertia only) as one regressor product, (S, n, 6)."""
    Y, masks = _regressors(study), _side_masks(study)
    out = np.empty((len(bodies), study.n_instants, 6))
    for side in ("right", "left"):
        P = np.stack([dynamic_parameters(b, side) for b in bodies], axis=1)  # (70, S)
        out[:, masks[side]] = (Y[side] @ P).reshape(-1, 6, len(bodies)).transpose(2, 0, 1)
    return out


def brute_force_torques(study: SagittalStudy, body: SagittalBody) -> np.ndarray:
    """M1…M6 of one (perturbed) body by RNEA at every instant, (n, 6)."""
    return _ida(body, study.motions).torques_Nm


def _brute_chunk(study: SagittalStudy, family: str, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref, rng = study.reference.torques_Nm, study.torque_range_Nm
    rmse = np.empty((len(eps), 6))
    inst = np.zeros_like(ref)
    for k, e in enumerate(eps):
        m = brute_force_torques(study, perturb_body(study.body, family, e))
        d = np.abs(m - ref)
        rmse[k] = np.sqrt((d**2).mean(axis=0))
        np.maximum(inst, d, out=inst)
    return rmse, inst


@dataclass(frozen=True, eq=False)
class BSPStudyResult:
    """One (family, level) of the BSP study.

    Attributes
    ----------
    rmse, nrmse : ndarray, shape (n_samples, 6)
        Per sample and torque (N·m, %).
    max_abs_error_Nm : ndarray, shape (n, 6)
        Instantaneous max over the samples of ``|M^NP − M^P|`` (Fig. 5.2 (a)).
    """

    family: str
    level_pct: float
    rmse: np.ndarray
    nrmse: np.ndarray
    max_abs_error_Nm: np.ndarray

    def summary(self) -> dict[str, dict[str, float]]:
        """``{torque: {rmse_mean, rmse_sd, rmse_max, nrmse_mean, nrmse_sd, nrmse_max}}``."""
        out = {}
        for j, t in enumerate(TORQUES):
            r, n = self.rmse[:, j], self.nrmse[:, j]
            out[t] = {"rmse_mean": r.mean(), "rmse_sd": r.std(ddof=1), "rmse_max": r.max(),
                      "nrmse_mean": n.mean(), "nrmse_sd": n.std(ddof=1), "nrmse_max": n.max()}
        return out


def _progress(total: int, progress: bool | None, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, file=sys.stderr, disable=None if progress is None else not progress,
                leave=False)


def bsp_study(study: SagittalStudy, family: str, level_pct: float, *, n_samples: int = 1000, seed: int = 0,
              method: Literal["auto", "regressor", "brute"] = "auto", executor: cf.Executor | None = None,
              chunk: int = 100, progress: bool | None = None) -> BSPStudyResult:
    """Monte Carlo of one BSP family at one error level (Section 5.4.1, Tables 5.1–5.2).

    Parameters
    ----------
    family : {"mass", "length", "com_x", "com_z", "inertia"}
    level_pct : float
        Maximum error 3σ in % of each value.
    n_samples : int
        1000 in the thesis.
    seed : int
        See :func:`draw_errors`.
    method : {"auto", "regressor", "brute"}
        ``"regressor"``: exact propagation through ``τ = Y π`` (not for ``length``);
        ``"brute"``: RNEA per sample; ``"auto"``: regressor unless the family is ``length``.
    executor : concurrent.futures.Executor, optional
        Runs the brute-force chunks (default :class:`InProcessExecutor`); the regressor path
        is one matrix product in this process.
    chunk : int
        Samples per task.
    progress : bool, optional
        tqdm bar on stderr; ``None`` shows it only on a terminal.
    """
    eps = draw_errors(family, level_pct, n_samples, seed=seed)
    if method == "auto":
        method = "brute" if family == "length" else "regressor"
    if method == "regressor" and family == "length":
        raise ValueError("length perturbations move the joints: the regressor cannot propagate them (use 'brute')")
    ref, rng = study.reference.torques_Nm, study.torque_range_Nm
    rmse = np.empty((n_samples, 6))
    inst = np.zeros_like(ref)
    bar = _progress(n_samples, progress, f"{family} {level_pct:g}%")
    starts = range(0, n_samples, chunk)
    try:
        if method == "regressor":
            Y, masks = _regressors(study), _side_masks(study)
            pi0 = {side: dynamic_parameters(study.body, side) for side in ("right", "left")}
            for s in starts:
                bodies = [perturb_body(study.body, family, e) for e in eps[s:s + chunk]]
                sumsq = np.zeros((6, len(bodies)))
                for side in ("right", "left"):
                    dpi = np.stack([dynamic_parameters(b, side) for b in bodies], axis=1) - pi0[side][:, None]
                    d = np.abs(Y[side] @ dpi).reshape(-1, 6, len(bodies))  # ΔM = Y Δπ, (n_side, 6, S)
                    sumsq += (d**2).sum(axis=0)
                    inst[masks[side]] = np.maximum(inst[masks[side]], d.max(axis=2))
                rmse[s:s + len(bodies)] = np.sqrt(sumsq.T / study.n_instants)
                bar.update(len(bodies))
        elif method == "brute":
            ex = executor or InProcessExecutor()
            futs = {ex.submit(_brute_chunk, study, family, eps[s:s + chunk]): s for s in starts}
            for fut in cf.as_completed(futs):
                s = futs[fut]
                r, i = fut.result()
                rmse[s:s + len(r)] = r
                np.maximum(inst, i, out=inst)
                bar.update(len(r))
        else:
            raise ValueError(f"method={method!r}: use 'auto', 'regressor' or 'brute'")
    finally:
        bar.close()
    return BSPStudyResult(family, float(level_pct), rmse, 100.0 * rmse / rng, inst)


def bsp_study_all(study: SagittalStudy, *, n_samples: int = 1000, seed: int = 0, executor: cf.Executor | None = None,
                  progress: bool | None = None, families: Iterable[str] = FAMILIES,
                  levels: Iterable[float] = LEVELS_PCT) -> dict[str, dict[str, BSPStudyResult]]:
    """:func:`bsp_study` for every family and level: ``{family: {"5": result, …}}``."""
    return {f: {f"{lv:g}": bsp_study(study, f, lv, n_samples=n_samples, seed=seed, executor=executor,
                                     progress=progress) for lv in levels} for f in families}


def first_order_rmse(study: SagittalStudy, family: str, level_pct: float, *, h: float = 1e-6) -> np.ndarray:
    """Analytic ``sqrt(E[RMSE²])`` per torque by first-order covariance propagation, (6,).

    ``ΔM ≈ Y (∂π/∂ε) ε`` with ``ε ~ N(0, σ² I)``, σ = level/300, so
    ``E[RMSE²] = σ²/n · ‖Y ∂π/∂ε‖²_F`` row-wise per torque.  ∂π/∂ε by central differences of
    :func:`dynamic_parameters` (π is a polynomial of low degree in ε).  Not for ``length``.
    """
    if family == "length":
        raise ValueError("first_order_rmse propagates through the regressor; length is not linear in π")
    Y, masks = _regressors(study), _side_masks(study)
    sigma = level_pct / 300.0
    mse = np.zeros(6)
    for side in ("right", "left"):
        J = np.empty((70, len(SEGMENTS)))
        for k in range(len(SEGMENTS)):
            e = np.zeros(len(SEGMENTS))
            e[k] = h
            J[:, k] = (dynamic_parameters(perturb_body(study.body, family, e), side)
                       - dynamic_parameters(perturb_body(study.body, family, -e), side)) / (2 * h)
        A = (Y[side] @ J).reshape(-1, 6, len(SEGMENTS))
        mse += sigma**2 * (A**2).sum(axis=(0, 2))
    return np.sqrt(mse / study.n_instants)


# ------------------------------------------------------------------------ weights study
def weights_study(study: SagittalStudy, kinds: Sequence[str] = ("W1", "W2")) -> dict[str, dict]:
    """IDA with other consistency weights (Section 5.4.2, Table 5.3, Fig. 5.3).

    Each weighting gives new consistent points (same lengths), new coordinates and Bézier
    curves (orders chosen again), and an IDA with the reference BSP, compared instant by
    instant with the reference torques.

    Returns
    -------
    dict
        ``{kind: {"rmse": (6,), "nrmse": (6,), "abs_error_Nm": (n, 6), "max_point_shift_m": float}}``.
    """
    out = {}
    for kind in kinds:
        pts = study.consistent(kind)
        motions = period_motions(study.body, study.t_s, pts, study.periods, tol_rad=study.bezier_tolerance[0],
                                 tol_m=study.bezier_tolerance[1], margin_s=study.bezier_margin_s)
        res = _ida(study.body, motions)
        stats = error_statistics(study.reference.torques_Nm, res.torques_Nm, study.torque_range_Nm)
        out[kind] = {**stats, "abs_error_Nm": np.abs(res.torques_Nm - study.reference.torques_Nm),
                     "max_point_shift_m": float(np.abs(pts - study.points).max())}
    return out



def refit_noise_floor(study: SagittalStudy, *, margin_s: float = 0.15) -> dict[str, np.ndarray]:
    """Control for :func:`weights_study`: the *reference* points fitted again with another
    Bézier window (``margin_s`` instead of the study's), orders chosen again, IDA, errors
    against the reference.  Whatever this gives is refit noise, not an effect of the weights.

    Returns
    -------
    dict
        ``{"rmse": (6,), "nrmse": (6,), "margin_s": float}``.
    """
    motions = period_motions(study.body, study.t_s, study.points, study.periods, tol_rad=study.bezier_tolerance[0],
                             tol_m=study.bezier_tolerance[1], margin_s=margin_s)
    res = _ida(study.body, motions)
    return {**error_statistics(study.reference.torques_Nm, res.torques_Nm, study.torque_range_Nm),
            "margin_s": float(margin_s)}


def reference_vs_plates(study: SagittalStudy, trial: Trial) -> dict[str, np.ndarray | float]:
    """The reference ground wrench at the stance ankle against the plates (sum of all plates,
    at the marker rate, interpolated to the 1 ms grid): an independent check of the driven
    2D IDA.  In single support the plates carry the stance foot only, so the two should agree
    up to model and marker error; ``M1_plates = −M_y`` of the plate wrench about the stance
    ankle is the plates' estimate of M1 (foot inertia neglected, < 1 N·m).

    Returns
    -------
    dict
        ``"rmse"``: (3,) RMSE of ``(F_x, F_z, M_y)`` [N, N, N·m]; ``"max_abs_My_Nm"``;
        ``"M1_plates"``: (n,) on the study's instants; ``"start_M1"``: (n_periods, 2) M1 of
        the reference and of the plates at the first instant of each single support.
    """
    plates = trial.plates_at_marker_rate()
    if not plates:
        raise ValueError(f"{trial.path}: no force plates to compare the reference with")
    F = sum(p.force_N for p in plates)
    ref = study.reference
    err, m1p, start = [], [], []
    for i, mo in enumerate(study.motions):
        ankle = study.points[:, POINTS.index(f"ankle_{mo.period.stance[0]}")]
        a3 = np.column_stack([ankle[:, 0], np.zeros(len(ankle)), ankle[:, 1]])
        my = sum(p.moment_about(a3)[:, 1] for p in plates)
        meas = np.column_stack([np.interp(mo.t_s, study.t_s, F[:, 0]), np.interp(mo.t_s, study.t_s, F[:, 2]),
                                np.interp(mo.t_s, study.t_s, my)])
        sel = ref.period_index == i
        err.append(ref.ground_wrench[sel] - meas)
        m1p.append(-meas[:, 2])
        start.append((ref.torques_Nm[sel][0, 0], -meas[0, 2]))
    e = np.concatenate(err)
    return {"rmse": np.sqrt((e ** 2).mean(axis=0)), "max_abs_My_Nm": float(np.abs(e[:, 2]).max()),
            "M1_plates": np.concatenate(m1p), "start_M1": np.array(start)}


# --------------------------------------------------------------------- force-plate study
def _hip_motion(body: SagittalBody, mo: PeriodMotion) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hip-rooted (q, v, a) of a period from its stance-rooted motion, and θ_foot (n,)."""
    q, v, a = mo.q, mo.v, mo.a
    th, thd, thdd = (np.cumsum(x[:, 2:], axis=1) for x in (q, v, a))  # absolute angles, chain order
    Ld = dict(zip(SEGMENT_NAMES, body.lengths_m))
    s = mo.period.stance[0]
    pos, vel, acc = q[:, :2].copy(), v[:, :2].copy(), a[:, :2].copy()
    for j, L in ((1, Ld[f"shank_{s}"]), (2, Ld[f"thigh_{s}"])):  # ankle→knee→hip: "up" = (sin θ, cos θ)
        t, td, tdd = th[:, j], thd[:, j], thdd[:, j]
        pos += L * np.column_stack([np.sin(t), np.cos(t)])
        vel += L * np.column_stack([np.cos(t) * td, -np.sin(t) * td])
        acc += L * np.column_stack([np.cos(t) * tdd - np.sin(t) * td**2, -np.sin(t) * tdd - np.cos(t) * td**2])

    def hip_q(x: np.ndarray) -> np.ndarray:  # x: absolute angles (n, 7) in stance-rooted chain order
        return np.column_stack([x[:, 3], x[:, 2] - x[:, 3], x[:, 1] - x[:, 2], x[:, 0] - x[:, 1],
                                x[:, 4] - x[:, 3], x[:, 5] - x[:, 4], x[:, 6] - x[:, 5]])

    return (np.column_stack([pos, hip_q(th)]), np.column_stack([vel, hip_q(thd)]),
            np.column_stack([acc, hip_q(thdd)]), th[:, 0])


def _bottom_up(body: SagittalBody, study: SagittalStudy, wrench: np.ndarray) -> np.ndarray:
    """Stance torques M1–M3 (n, 3) by RNEA on the hip-rooted model with ``wrench`` (n, 3) =
    (F_x, F_z, M_y about the ankle) applied by the ground on the stance foot; also returns the
    root residual in columns 3–5."""
    out = np.empty((study.n_instants, 6))
    row = 0
    models = {s: build_hip_model(body, s) for s in ("right", "left")}
    for mo in study.motions:
        model = models[mo.period.stance]
        data = model.createData()
        foot = model.getJointId("ankle_s")
        cols = [model.joints[model.getJointId(j)].idx_v for j in ("ankle_s", "knee_s", "hip_s")]
        fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            fext.append(pin.Force.Zero())
        q, v, a, th_foot = _hip_motion(body, mo)
        for i in range(len(q)):
            fx, fz, my = wrench[row + i]
            c, s_ = math.cos(th_foot[i]), math.sin(th_foot[i])
            # lab → foot frame (R = RY(θ), local = Rᵀ lab)
            f_loc = np.array([c * fx - s_ * fz, 0.0, s_ * fx + c * fz])
            fext[foot] = pin.Force(f_loc, np.array([0.0, my, 0.0]))
            tau = pin.rnea(model, data, q[i], v[i], a[i], fext)
            out[row + i, :3] = tau[cols]
            out[row + i, 3:] = tau[:3]
        row += len(q)
    return out


def force_plate_study(study: SagittalStudy, errors: Mapping[str, Mapping[str, float]] = FORCE_PLATE_ERRORS) -> dict:
    """Stance-leg torques from the ground up with force-plate errors (Section 5.4.3, Table 5.4).

    The ground wrench of the reference IDA (at the stance ankle) plus a constant error in one
    component is applied to the stance foot of the hip-rooted model; RNEA then gives M1–M3
    bottom-up.  Errors are compared with the bottom-up torques of the unperturbed wrench (which
    equal the reference ones to round-off).

    Returns
    -------
    dict
        ``{"Fx": {"0.2": {"M1": {"rmse", "nrmse"}, …}, …}, …, "lever_arm_Nm_per_N": {"knee_Fx",
        "hip_Fx", "knee_Fz", "hip_Fz"}, "consistency_Nm": max |bottom-up − reference|,
        "root_residual": max |root wrench| of the unperturbed bottom-up run}``.
    """
    body, w0 = study.body, study.reference.ground_wrench
    base = _bottom_up(body, study, w0)
    rng = study.torque_range_Nm[:3]
    out: dict = {"consistency_Nm": float(np.abs(base[:, :3] - study.reference.torques_Nm[:, :3]).max()),
                 "root_residual": float(np.abs(base[:, 3:]).max())}
    col = {"Fx": 0, "Fz": 1, "My": 2}
    for comp, levels in errors.items():
        out[comp] = {}
        for lv, mag in levels.items():
            w = w0.copy()
            w[:, col[comp]] += mag
            d = _bottom_up(body, study, w)[:, :3] - base[:, :3]
            r = np.sqrt((d**2).mean(axis=0))
            out[comp][lv] = {t: {"rmse": r[j], "nrmse": 100.0 * r[j] / rng[j]} for j, t in enumerate(STANCE_TORQUES)}
    unit = {}
    for comp in ("Fx", "Fz"):
        w = w0.copy()
        w[:, col[comp]] += 1.0
        d = _bottom_up(body, study, w)[:, :3] - base[:, :3]
        unit[f"knee_{comp}"], unit[f"hip_{comp}"] = np.sqrt((d[:, 1:] ** 2).mean(axis=0))
    out["lever_arm_Nm_per_N"] = unit
    return out


# -------------------------------------------------------------------------- envelopes
def envelope(study: SagittalStudy, per_instant: np.ndarray, *, n_points: int = 101) -> np.ndarray:
    """Max over periods of a per-instant quantity ``(n, k)`` resampled to % single support,
    ``(n_points, k)`` (for Figs. 5.2 and 5.3)."""
    grid = np.linspace(0.0, 100.0, n_points)
    out = np.full((n_points, per_instant.shape[1]), -np.inf)
    for i in range(len(study.motions)):
        sel = study.reference.period_index == i
        x = np.linspace(0.0, 100.0, sel.sum())
        vals = np.column_stack([np.interp(grid, x, per_instant[sel, j]) for j in range(per_instant.shape[1])])
        np.maximum(out, vals, out=out)
    return out


# ------------------------------------------------------------------------ tables, results
def thesis_tables() -> dict:
    """Thesis Tables 5.1–5.4 as cited data (``gaitlib/tables/thesis_tables_5.toml``)."""
    import tomllib
    from importlib.resources import files

    return tomllib.loads(files("gaitlib").joinpath("tables/thesis_tables_5.toml").read_text(encoding="utf-8"))


_STAT_LABELS = {"rmse_mean": "mean RMSE [Nm]", "rmse_sd": "sd RMSE [Nm]", "rmse_max": "max RMSE [Nm]",
                "nrmse_mean": "mean NRMSE [%]", "nrmse_sd": "sd NRMSE [%]", "nrmse_max": "max NRMSE [%]"}
_FAMILY_LABELS = {"mass": "mass", "length": "length", "com_x": "COM x'G", "com_z": "COM z'G", "inertia": "inertia"}


def bsp_table_rows(summary: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]],
                   torques: Sequence[str]) -> tuple[list[dict], list[str]]:
    """Rows in the layout of Tables 5.1/5.2 (one row per family and statistic, one column per
    torque and level) from ``{family: {level: {torque: {stat: value}}}}`` (our JSON layout).

    Returns ``(rows, columns)`` for :func:`gaitlib.core.formatting.format_table`.
    """
    cols = ["family", "statistic"] + [f"{t} {lv}%" for t in torques for lv in ("5", "10", "15")]
    rows = []
    for fam in FAMILIES:
        for stat, label in _STAT_LABELS.items():
            row = {"family": _FAMILY_LABELS[fam], "statistic": label}
            for t in torques:
                for lv in ("5", "10", "15"):
                    row[f"{t} {lv}%"] = float(summary[fam][lv][t][stat])
            rows.append(row)
    return rows, cols


def thesis_bsp_summary(table: Mapping) -> dict:
    """A thesis BSP table (5.1 or 5.2) re-keyed as ``{family: {level: {torque: {stat}}}}``."""
    out: dict = {}
    for fam, per_torque in table.items():
        out[fam] = {lv: {t: {s: v[i] for s, v in stats.items()} for t, stats in per_torque.items()}
                    for i, lv in enumerate(("5", "10", "15"))}
    return out


def results_dict(study: SagittalStudy, bsp: Mapping[str, Mapping[str, BSPStudyResult]], weights: Mapping[str, dict],
                 force_plate: Mapping, *, n_samples: int, bsp_study_seconds: float,
                 refit: Mapping | None = None, plates: Mapping | None = None) -> dict:
    """Headline numbers of the chapter in the layout of ``results/uncertainty.json``
    (``refit``: :func:`refit_noise_floor`; ``plates``: :func:`reference_vs_plates`)."""
    orders = np.array([m.orders for m in study.motions])
    return {
        "n_samples": n_samples,
        "n_periods": len(study.periods),
        "n_instants": study.n_instants,
        "bsp_study_seconds": bsp_study_seconds,
        "torque_range_Nm": dict(zip(TORQUES, study.torque_range_Nm)),
        "bezier_orders": {c: {"min": int(orders[:, k].min()), "median": float(np.median(orders[:, k])),
                              "max": int(orders[:, k].max())} for k, c in enumerate(COORDINATES)},
        "bsp": {f: {lv: r.summary() for lv, r in levels.items()} for f, levels in bsp.items()},
        "weights": {k: {t: {"rmse": v["rmse"][j], "nrmse": v["nrmse"][j]} for j, t in enumerate(TORQUES)}
                    for k, v in weights.items()},
        "force_plate": {c: force_plate[c] for c in FORCE_PLATE_ERRORS},
        "lever_arm_Nm_per_N": {k: force_plate["lever_arm_Nm_per_N"][k] for k in ("knee_Fx", "hip_Fx")},
        "bezier_margin_s": study.bezier_margin_s,
        **({"weights_refit_noise": {"margin_s": refit["margin_s"],
                                    **{t: {"rmse": refit["rmse"][j], "nrmse": refit["nrmse"][j]}
                                       for j, t in enumerate(TORQUES)}}} if refit is not None else {}),
        **({"reference_vs_plates": {"rmse_Fx_N": plates["rmse"][0], "rmse_Fz_N": plates["rmse"][1],
                                    "rmse_My_Nm": plates["rmse"][2], "max_abs_My_Nm": plates["max_abs_My_Nm"],
                                    "min_start_M1_Nm": float(plates["start_M1"][:, 0].min())}}
           if plates is not None else {}),
    }


def reference_vs_3d(study: SagittalStudy, ida3d) -> dict[str, dict[str, float]]:
    """The 2D reference stance torques M1–M3 against the sagittal components of the 3D IDA
    of the same trial (:func:`gaitlib.kinetics.pipeline.run_ida`, CFP sharing; same sign convention:
    moment about the left axis exerted by the proximal segment on the distal one), over the
    instants where the 3D torques are defined.

    Returns
    -------
    dict
        ``{"M1" | "M2" | "M3": {"rmse_Nm", "r", "peak_2d_Nm", "peak_3d_Nm"}}`` pooled over
        the periods.
    """
    from gaitlib.studies.pig import our_sagittal

    ours = our_sagittal(ida3d.model, ida3d.torques["cfp"])
    out = {}
    for k, joint in enumerate(("ankle", "knee", "hip")):
        a2, a3 = [], []
        for i, (p, mo) in enumerate(zip(study.periods, study.motions)):
            m = study.reference.period_index == i
            x3 = np.interp(mo.t_s, ida3d.motion.t_s, ours[(joint, p.stance)])
            ok = np.isfinite(x3)
            a2.append(study.reference.torques_Nm[m, k][ok])
            a3.append(x3[ok])
        a2, a3 = np.concatenate(a2), np.concatenate(a3)
        out[TORQUES[k]] = {"rmse_Nm": float(np.sqrt(np.mean((a2 - a3) ** 2))), "r": float(np.corrcoef(a2, a3)[0, 1]),
                           "peak_2d_Nm": float(np.abs(a2).max()), "peak_3d_Nm": float(np.abs(a3).max())}
    return out
