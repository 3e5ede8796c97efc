"""Streaming inverse dynamics: joint torques frame by frame, with a fixed, stated lag.

:class:`StreamingIDA` is built once from a subject model (:meth:`StreamingIDA.from_calibration`
fits it on a calibration window: the first seconds of a walk, or a static trial) and is then
fed one frame at a time — that frame's markers and the plate samples of that frame — with
:meth:`StreamingIDA.push`. Once the window is full, each push returns the joint torques of the
frame ``lag_frames`` earlier. The chain per frame mirrors the offline one of
:mod:`gaitlib.kinetics.pipeline` (thesis Chapter 4), each step made causal and cheap:

1. joint centres and axes of the new frame from its markers: the marker-set rules (those
   :func:`gaitlib.motion.markers.joint_targets` evaluates, unfiltered) compiled once into one
   Python function on 3-vectors (:class:`FrameRules`), the segment axes orthonormalised by
   one stacked SVD;
2. kinematic consistency of that frame (the counterpart of Eq. 4.1, as
   :func:`gaitlib.motion.consistency.solve_consistency`) by Gauss–Newton from the constant-velocity
   prediction of the last two solutions; one step per frame (``gn_steps``), more only when
   the step is still large (a jump in the markers), the Jacobians of all targets from one
   ``computeJointJacobians`` (:class:`FrameConsistency`);
3. its independent coordinates z (Section 4.3.2), angles unwrapped against the previous frame;
4. z, ż, z̈ of the frame ``k = lag_frames`` back from one linear filter of the last
   ``past_frames + 1 + k`` frames, three dot products with precomputed weights per
   coordinate, in place of the offline SSA + splines: by default (:meth:`from_calibration`)
   the weights are fitted, per coordinate, to reproduce the offline smoothing of the
   calibration window (:func:`calibrated_filter_weights`, a lagged Wiener-type estimate,
   exact on low-order polynomials); else a local polynomial least-squares fit
   (Savitzky–Golay, :func:`local_fit_weights`). The **algorithmic lag is exactly k
   frames**, ``k / rate`` s (50 ms for k = 5 at 100 Hz);
5. (q, v, a) from z (:func:`state_from_independent_frame`, Eqs. 3.92–3.93, the one-frame
   form of :func:`gaitlib.motion.coordinates.state_from_independent`), one ``rnea`` → G̃ (Eq. 4.6);
6. support phase from the plates of that frame (a foot is on the ground when its plate's
   vertical force exceeds ``threshold_N``, the 20 N of the offline event refinement);
   single support: G̃ to the stance foot; double support: CFP with both plates (Eq. 4.8,
   :func:`cfp_two_plates_frame`, the one-frame form of
   :func:`gaitlib.kinetics.sharing.share_cfp_two_plates`). Eq. 4.8 needs the toe off ``t_t`` of the
   trailing foot, which lies in the future: the stream predicts it as the leading foot's
   strike plus the median duration of the double supports seen so far (from the
   calibration window at first);
7. joint torques with those foot wrenches: a second ``rnea`` with them as external forces
   (Appendix B, as :func:`gaitlib.kinetics.inverse_dynamics.joint_torques`).

Nothing per frame allocates more than a few small arrays; the buffers are preallocated.
:func:`offline_local_fit_torques` is the offline chain with the stream's own local fit in
place of SSA + splines (the comparison "like with like" of the benchmark).

Accuracy (``benchmarks/realtime.py``): against that same-filter chain the stream differs only
by what streaming changes (one Gauss–Newton step, causal phases, predicted toe offs). Against
the chapters' chain the difference is the filter: almost all of it comes from z̈ — the root
translation's and the trunk's accelerations, through G̃ into the stance leg's frontal-plane
moments — which the zero-phase SSA + splines smooth more than a filter ending k frames after
the output frame can. A local polynomial fit leaves the worst joint at ≈ 13 % of its range
at 50 ms; the calibrated filter, which learns how the offline chain smooths each
coordinate, brings it to ≈ 5 %.

Conventions (lab axes, units, wrench signs) are those of :mod:`gaitlib`.
"""

from __future__ import annotations

import ast
import gc
import math
import time
from dataclasses import dataclass, replace
from math import factorial

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv as _posv

from gaitlib.body.anthropometry import trial_geometry
from gaitlib.body.subject import SubjectModel, fit_subject_model
from gaitlib.protocols.targets import Target
from gaitlib.motion.coordinates import independent_coordinates, state_from_independent
from gaitlib.motion.markers import joint_targets
from gaitlib.protocols.protocol import resolve_protocol
from gaitlib.motion.consistency import solve_consistency
from gaitlib.kinetics.inverse_dynamics import (
    ANKLE_FRAME,
    FOOT_JOINT,
    frame_positions,
    inverse_dynamics,
    joint_torques,
)
from gaitlib.motion.coordinates import Motion
from gaitlib.core.errors import GaitlibError
from gaitlib.io.trial import Trial
from gaitlib.protocols.markersets import MarkerSet, rule_symbols
from gaitlib.protocols.protocol import ResolvedProtocol

__all__ = [
    "FrameConsistency",
    "FrameRules",
    "StreamError",
    "StreamFrame",
    "StreamingIDA",
    "accuracy_against_offline",
    "calibrated_filter_weights",
    "cfp_two_plates_frame",
    "local_fit_weights",
    "offline_local_fit_torques",
    "savitzky_golay_coefficients",
    "state_from_independent_frame",
    "stream_report",
]

SIDES = ("left", "right")
#: Stages of one push, in order, timed by :meth:`StreamingIDA.push` (``stage_s``).
STAGES = ("rules", "consistency", "z", "fit_state", "dynamics", "sharing_torques")


class StreamError(GaitlibError, ValueError):
    """Bad input to :class:`StreamingIDA` (wrong marker or plate layout, bad options,
    degenerate marker geometry in a frame)."""


def savitzky_golay_coefficients(lag_frames: int, order: int, dt_s: float, *, past_frames: int | None = None
                                ) -> np.ndarray:
    """Weights of a local polynomial least-squares fit: value, first and second derivative.

    Fitting ``x(t) = Σ_j c_j (t − t_c)^j`` (j ≤ ``order``) to the ``past_frames`` samples
    before ``t_c``, the sample at ``t_c`` and the ``lag_frames`` samples after it gives
    ``x(t_c) = c_0``, ``ẋ(t_c) = c_1``, ``ẍ(t_c) = 2 c_2``, each a fixed linear
    combination of the samples (Savitzky & Golay 1964; centred when ``past_frames`` equals
    ``lag_frames``, the default). Evaluated as soon as the newest sample arrives, the
    result lags it by ``lag_frames`` samples.

    Returns
    -------
    ndarray, shape (3, past_frames + 1 + lag_frames)
        Rows: value, derivative (1/s), second derivative (1/s²) weights, oldest sample first.

    References
    ----------
    Savitzky A, Golay MJE (1964). Smoothing and differentiation of data by simplified least
    squares procedures. Anal Chem 36:1627–1639.
    """
    past = lag_frames if past_frames is None else past_frames
    if lag_frames < 0 or past < 0 or order < 2 or order > past + lag_frames:
        raise StreamError(f"local polynomial fit needs lag_frames, past_frames ≥ 0 and 2 ≤ order ≤ "
                          f"past_frames + lag_frames (got lag_frames={lag_frames}, past_frames={past}, order={order})")
    tau = np.arange(-past, lag_frames + 1) * dt_s
    V = np.vander(tau, order + 1, increasing=True)
    coef = np.linalg.pinv(V)  # (order+1, W): c = coef @ x
    return np.stack([coef[d] * factorial(d) for d in range(3)])


def local_fit_weights(lag_frames: int, dt_s: float, *, past_frames: int | None = None, order: int = 3,
                      acc_past_frames: int | None = None, acc_order: int | None = None) -> np.ndarray:
    """Weights of the stream's filter: value and first derivative from one local polynomial
    fit (``past_frames``, ``order``), second derivative from another (``acc_past_frames``,
    ``acc_order``; default the same fit), both ending ``lag_frames`` after the output
    sample (:func:`savitzky_golay_coefficients`), zero-padded to one window.

    Returns
    -------
    ndarray, shape (3, W)
        Rows: value, derivative (1/s), second derivative (1/s²), oldest sample first;
        ``W − 1 − lag_frames`` samples before the output sample.
    """
    past = lag_frames if past_frames is None else int(past_frames)
    acc_past = past if acc_past_frames is None else int(acc_past_frames)
    acc_order = order if acc_order is None else int(acc_order)
    pos = savitzky_golay_coefficients(lag_frames, order, dt_s, past_frames=past)
    acc = savitzky_golay_coefficients(lag_frames, acc_order, dt_s, past_frames=acc_past)
    W = max(past, acc_past) + 1 + lag_frames
    out = np.zeros((3, W))
    out[:2, W - pos.shape[1]:] = pos[:2]
    out[2, W - acc.shape[1]:] = acc[2]
    return out


def calibrated_filter_weights(z_raw: np.ndarray, reference: tuple[np.ndarray, np.ndarray, np.ndarray], dt_s: float,
                              *, lag_frames: int, past_frames: int, exact_degrees: tuple[int, int, int] = (1, 2, 3),
                              trim_frames: int = 0) -> np.ndarray:
    """Per-coordinate filter weights that make the stream's lagged linear filter the closest
    one to a reference smoother: the offline chain's (SSA + quintic splines, Section 4.3.2).

    For each coordinate j and derivative d (value, ẋ, ẍ), the weights w (one per sample of
    the window: ``past_frames`` before the output frame, it, ``lag_frames`` after) minimise
    ``Σ_n (w · z_raw[n − past … n + lag, j] − reference_d[n, j])²`` over the frames n of a
    calibration recording, subject to exactness on polynomials: ``Σ_i w_i τ_iᵐ = d!·[m = d]``
    for m ≤ ``exact_degrees[d]`` (τ_i the sample times relative to the output frame; a
    constant and a ramp pass through the value row, the derivative rows annihilate a
    constant, …, as a Savitzky–Golay fit of that degree). It is the finite-impulse-response
    Wiener estimate of the reference at the stated lag: causal up to ``lag_frames``, fitted
    where both are known and then applied to frames it has not seen. A tiny ridge (10⁻⁹ of
    the mean diagonal) keeps a coordinate that hardly moves in the window well posed (its
    weights tend to the smallest ones that meet the constraints).

    Parameters
    ----------
    z_raw : ndarray, shape (n_frames, n_coordinates)
        What the stream will filter: the coordinates from unfiltered markers.
    reference : (z, ż, z̈), each ndarray (n_frames, n_coordinates)
        The reference smoother's value and derivatives (1/s, 1/s²) on the same frames.
    dt_s : float
        Sample period, s.
    trim_frames : int
        Frames at each end of the recording left out of the fit (the reference's own end
        effects).

    Returns
    -------
    ndarray, shape (n_coordinates, 3, past_frames + 1 + lag_frames)
        Oldest sample first, as :func:`local_fit_weights` per coordinate.
    """
    from numpy.lib.stride_tricks import sliding_window_view

    z_raw = np.asarray(z_raw, float)
    n, nz = z_raw.shape
    lag, past = int(lag_frames), int(past_frames)
    W = past + 1 + lag
    if lag < 0 or past < 0 or len(exact_degrees) != 3 or any(not d <= m < W for d, m in enumerate(exact_degrees)):
        raise StreamError(f"calibrated filter needs lag_frames, past_frames ≥ 0 and derivative d exact up to a "
                          f"degree in [d, window − 1] (got lag {lag}, past {past}, degrees {exact_degrees})")
    out_frames = np.arange(past, n - lag)
    out_frames = out_frames[(out_frames >= trim_frames) & (out_frames < n - trim_frames)]
    ref = [np.asarray(r, float) for r in reference]
    if any(r.shape != z_raw.shape for r in ref):
        raise StreamError(f"reference z, ż, z̈ must each be {z_raw.shape}, got {[r.shape for r in ref]}")
    ok = np.isfinite(z_raw).all(axis=1) & np.all([np.isfinite(r).all(axis=1) for r in ref], axis=0)
    win = sliding_window_view(z_raw, W, axis=0)  # (n − W + 1, nz, W): window ending at frame i + W − 1
    whole = np.array([ok[f - past:f + lag + 1].all() for f in out_frames], dtype=bool)
    out_frames = out_frames[whole]
    if len(out_frames) < 2 * W:
        raise StreamError(f"calibrated filter of {W} weights needs at least {2 * W} complete calibration frames, "
                          f"got {len(out_frames)}")
    X = win[out_frames - past]  # (m, nz, W)
    centre = X[:, :, past]  # the output frame's own sample: removed (exact constants), better conditioned
    X = X - centre[:, :, None]
    tau = np.arange(-past, lag + 1) * dt_s
    weights = np.zeros((nz, 3, W))
    for d in range(3):
        C = np.vander(tau, exact_degrees[d] + 1, increasing=True).T  # (m + 1, W)
        c = np.zeros(len(C))
        c[d] = factorial(d)
        k = len(C)
        for j in range(nz):
            A = X[:, j]
            y = ref[d][out_frames, j] - (centre[:, j] if d == 0 else 0.0)
            H = A.T @ A
            H += 1e-9 * max(np.trace(H) / W, 1e-300) * np.eye(W)
            K = np.block([[H, C.T], [C, np.zeros((k, k))]])
            weights[j, d] = np.linalg.solve(K, np.concatenate([A.T @ y, c]))[:W]
    return weights


# ------------------------------------------------------------------ 1. compiled marker rules
_NAN = float("nan")
_EYE3 = np.eye(3)
_ZERO6 = np.zeros(6)
#: p @ _SKEW, reshaped (3, 3), is the cross-product matrix [p]ₓ.
_SKEW = np.array([[0, 0, 0, 0, 0, -1, 0, 1, 0], [0, 0, 1, 0, 0, 0, -1, 0, 0], [0, -1, 0, 1, 0, 0, 0, 0, 0]], float)


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _neg(a):
    return (-a[0], -a[1], -a[2])


def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


def _div(a, b):
    """Scalar a / b with NumPy's semantics for b = 0 (±inf, or NaN for 0/0)."""
    try:
        return a / b
    except ZeroDivisionError:
        return _NAN if a == 0 or a != a else math.copysign(math.inf, a) * math.copysign(1.0, b)


def _vdiv(a, s):
    return (_div(a[0], s), _div(a[1], s), _div(a[2], s))


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _dist(a, b):
    return _norm(_sub(a, b))


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _mid(*args):
    n = len(args)
    return (sum(a[0] for a in args) / n, sum(a[1] for a in args) / n, sum(a[2] for a in args) / n)


def _mid2(a, b):
    return ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2, (a[2] + b[2]) / 2)


def _unit(a, rule):
    n = _norm(a)
    if n < 1e-12:  # NaN (a missing marker) passes and propagates, as in the offline rules
        raise StreamError(f"rule {rule!r}: unit() of a zero-length vector (coincident markers?)")
    return (a[0] / n, a[1] / n, a[2] / n)


def _sqrt(x):
    return math.sqrt(x) if x >= 0 else _NAN


_RULE_NAMESPACE = {f.__name__: f for f in (_add, _sub, _neg, _scale, _div, _vdiv, _dot, _norm, _dist, _cross,
                                           _mid, _mid2, _unit, _sqrt)} | {"_cos": math.cos, "_sin": math.sin}
_VECTOR_FUNCTIONS = {"unit": ("_unit", "v"), "norm": ("_norm", "s"), "cross": ("_cross", "v"),
                     "dot": ("_dot", "s"), "dist": ("_dist", "s"), "mid": ("_mid", "v")}
_SCALAR_FUNCTIONS = {"sqrt": "_sqrt", "cos": "_cos", "sin": "_sin"}


def _rule_parameters(resolved: ResolvedProtocol, template: Trial, *, lumbar_dz_m: float | None) -> dict[str, float]:
    """The subject parameters :func:`gaitlib.motion.markers.joint_targets` gives the rules of
    ``resolved`` for the subject of ``template`` (same order of precedence)."""
    height = template.subject.require_height()
    if resolved.protocol.builder == "trial_template":
        dz = trial_geometry(height).pelvis_height_m if lumbar_dz_m is None else float(lumbar_dz_m)
        values = {"lumbar_dx": 0.0, "lumbar_dz": dz}
    else:
        from gaitlib.body.subject import protocol_parameters

        mass = template.subject.mass_kg
        values, _ = protocol_parameters(resolved, template.subject.processing, height_m=height,
                                        mass_kg=mass if mass else float("nan"), path=str(template.path),
                                        markers={mid: template.marker(lab) for mid, lab in resolved.label_of.items()})
    values["height_m"] = height
    return {**resolved.markerset.defaults(), **values}


class FrameRules:
    """The joint-centre and segment-axis rules of a marker set, compiled for one frame.

    The rules the offline chain evaluates on whole trajectories
    (:func:`gaitlib.protocols.joint_centres.evaluate_rules`, thesis Section 4.3.1; the HBM2 rules or
    Table A.1's) are translated once into the source of one Python function on 3-tuples of
    floats (rules in dependency order, subject parameters as constants), which is much
    cheaper per frame than NumPy on (1, 3) arrays. The segment axes are then stacked and
    orthonormalised by one SVD (the polar factor, as :meth:`gaitlib.protocols.joint_centres.JointCentres.axes`).

    Parameters
    ----------
    markerset : MarkerSet
    marker_index : dict
        Marker id → its column in a frame's ``(n_markers, 3)`` array.
    params : dict
        Parameter → value (SI), e.g. from :func:`_rule_parameters`.
    targets : tuple of Target
        The consistency targets: ``point`` targets give joint centres (rows of
        :attr:`points`), ``axes`` targets segment rotations, in this order.
    """

    def __init__(self, markerset: MarkerSet, marker_index: dict[str, int], params: dict[str, float],
                 targets: tuple[Target, ...]) -> None:
        ms = markerset
        self.point_sources = tuple(t.source for t in targets if t.kind == "point")
        self.axes_sources = tuple(t.source for t in targets if t.kind == "axes")
        point_syms = [ms.joint_id(s) if s in ms.joints else s for s in self.point_sources]
        axis_syms = [ms.segments[s].axis_symbols for s in self.axes_sources]
        wanted = point_syms + [s for syms in axis_syms for s in syms]
        order = self._dependency_order(ms, wanted)
        markers = [s for s in order if s not in ms.trees and s in ms.markers]
        missing = [s for s in markers if s not in marker_index]
        if missing:
            raise StreamError(f"marker set {ms.name!r}: the frame layout lacks marker(s) {', '.join(missing)}")
        unknown = [s for s in order if s not in ms.trees and s not in ms.markers and s not in params]
        if unknown:
            raise StreamError(f"marker set {ms.name!r}: parameter(s) without value: {', '.join(unknown)}")
        self.marker_columns = np.array([marker_index[m] for m in markers], dtype=int)
        var = {s: f"x{i}" for i, s in enumerate(order)}
        kind: dict[str, str] = {}
        lines = []
        for i, m in enumerate(markers):
            lines.append(f"    {var[m]} = m[{i}]")
            kind[m] = "v"
        for s in order:
            if s in ms.trees:
                code, kind[s] = self._emit(ms.trees[s].body, s, var, kind, ms.rules[s])
                lines.append(f"    {var[s]} = {code}")
            elif s not in ms.markers:
                lines.append(f"    {var[s]} = {float(params[s])!r}")
                kind[s] = "s"
        for s in wanted:
            if kind[s] != "v":
                raise StreamError(f"marker set {ms.name!r}: rule {s!r} is a scalar, a target needs a vector")
        pts = ", ".join(var[s] for s in point_syms)
        flat = ", ".join(f"*{var[s]}" for s in point_syms + [s for syms in axis_syms for s in syms])
        dets = ", ".join(f"_dot({var[u]}, _cross({var[v]}, {var[w]}))" for u, v, w in axis_syms)
        det = f"min({dets}, 1.0)" if dets else "1.0"
        self.source = "def frame_rules(m):\n" + "\n".join(lines) + f"\n    return [{flat}], {det}\n"
        self._n_points = len(point_syms)
        self._n_axes = len(axis_syms)
        namespace = dict(_RULE_NAMESPACE)
        exec(compile(self.source, f"<rules of {ms.name}>", "exec"), namespace)  # noqa: S102 (our own generated code)
        self._fn = namespace["frame_rules"]
        self._name = ms.name

    @staticmethod
    def _dependency_order(ms: MarkerSet, wanted: list[str]) -> list[str]:
        """Every symbol the wanted rules need, each after its dependencies (depth first)."""
        order: list[str] = []
        done: set[str] = set()
        active: set[str] = set()

        def visit(s: str) -> None:
            if s in done:
                return
            if s in active:
                raise StreamError(f"marker set {ms.name!r}: dependency cycle through {s!r}")
            active.add(s)
            if s in ms.trees:
                for d in sorted(rule_symbols(ms.trees[s])):
                    visit(d)
            active.discard(s)
            done.add(s)
            order.append(s)

        for w in wanted:
            visit(w)
        return order

    def _emit(self, node: ast.AST, rule: str, var: dict, kind: dict, expr: str) -> tuple[str, str]:
        """Python source and kind (``"v"`` vector, ``"s"`` scalar) of one rule sub-expression."""

        def fail(msg: str) -> StreamError:
            return StreamError(f"rule {rule!r}: {msg} in {expr!r}")

        def emit(n: ast.AST) -> tuple[str, str]:
            if isinstance(n, ast.Constant):
                return repr(float(n.value)), "s"
            if isinstance(n, ast.Name):
                if n.id not in var:
                    raise fail(f"undefined symbol {n.id!r}")
                return var[n.id], kind[n.id]
            if isinstance(n, ast.UnaryOp):
                c, k = emit(n.operand)
                if isinstance(n.op, ast.USub):
                    return (f"_neg({c})" if k == "v" else f"(-{c})"), k
                return c, k
            if isinstance(n, ast.BinOp):
                (a, ka), (b, kb) = emit(n.left), emit(n.right)
                if isinstance(n.op, (ast.Add, ast.Sub)):
                    if ka != kb:
                        raise fail("cannot add/subtract a vector and a scalar")
                    if ka == "v":
                        return f"{'_add' if isinstance(n.op, ast.Add) else '_sub'}({a}, {b})", "v"
                    return f"({a} {'+' if isinstance(n.op, ast.Add) else '-'} {b})", "s"
                if isinstance(n.op, ast.Mult):
                    if ka == kb == "v":
                        raise fail("vector * vector is undefined")
                    if ka == "v":
                        return f"_scale({b}, {a})", "v"
                    if kb == "v":
                        return f"_scale({a}, {b})", "v"
                    return f"({a} * {b})", "s"
                if kb == "v":
                    raise fail("cannot divide by a vector")
                return (f"_vdiv({a}, {b})", "v") if ka == "v" else (f"_div({a}, {b})", "s")
            if isinstance(n, ast.Call):
                f = n.func.id  # type: ignore[attr-defined]
                args = [emit(x) for x in n.args]
                want = "v" if f in _VECTOR_FUNCTIONS else "s"
                if any(k != want for _, k in args):
                    raise fail(f"{f}() needs {'vector' if want == 'v' else 'scalar'} arguments")
                codes = ", ".join(c for c, _ in args)
                if f == "unit":
                    return f"_unit({codes}, {rule!r})", "v"
                if f == "mid" and len(args) == 2:
                    return f"_mid2({codes})", "v"
                if f in _VECTOR_FUNCTIONS:
                    fn, k = _VECTOR_FUNCTIONS[f]
                    return f"{fn}({codes})", k
                return f"{_SCALAR_FUNCTIONS[f]}({codes})", "s"
            raise fail(f"unsupported node {type(n).__name__}")

        return emit(node)

    def __call__(self, markers_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint centres and segment rotations of one frame.

        Parameters
        ----------
        markers_m : ndarray, shape (n_markers, 3)
            The frame's markers, m (NaN for a missing one: its targets come out NaN).

        Returns
        -------
        points : ndarray, shape (n_points, 3), m
        axes : ndarray, shape (n_axes, 3, 3)
            Rotation matrices, columns u, v, w (NaN where a needed marker is missing).
        """
        values, det = self._fn(markers_m[self.marker_columns].tolist())  # det: smallest u·(v × w)
        flat = np.array(values)
        n3 = 3 * self._n_points
        points = flat[:n3].reshape(-1, 3)
        rows = flat[n3:].reshape(-1, 3, 3)  # rows u, v, w of each segment
        gram = np.matmul(rows, rows.transpose(0, 2, 1))
        if det > 0.0 and np.abs(gram - _EYE3).max() < 1e-12:
            return points, rows.transpose(0, 2, 1)  # already a rotation: the polar factor is itself
        M = rows.transpose(0, 2, 1)
        ok = np.isfinite(M).all(axis=(1, 2))
        R = np.full_like(M, np.nan)
        if ok.any():
            R[ok] = self._orthonormal(M[ok])
        return points, R

    def _orthonormal(self, M: np.ndarray) -> np.ndarray:
        if np.any(np.linalg.det(M) <= 1e-9):
            raise StreamError(f"marker set {self._name!r}: segment axes are not a right-handed triad")
        u, _, vt = np.linalg.svd(M)
        return u @ vt


# ------------------------------------------------------------------ 2. per-frame consistency
class FrameConsistency:
    """Weighted least-squares configuration of one frame (Pinocchio counterpart of Eq. 4.1).

    The objective of :func:`gaitlib.motion.consistency.solve_consistency` — ``½ Σ w_i ‖r_i(q)‖²``,
    point residuals ``p_model − p_target`` (m), axis residuals ``ℓ · log₃(R_targetᵀ R_model)``
    — minimised by damped Gauss–Newton steps on the configuration manifold. Per step one
    ``computeJointJacobians`` gives every target's Jacobian: with the world joint Jacobian
    ``J = [J_v; J_ω]`` (Pinocchio's ``data.J``) restricted to the joints supporting the
    target frame, a point at ``p`` moves with ``J_v − [p]ₓ J_ω`` and a frame with rotation
    ``R`` turns with ``Rᵀ J_ω`` in its own axes (its ``LOCAL`` angular Jacobian), times
    ``Jlog₃`` for the axis residuals. The target frames are placed from their joints' placements
    (one read per joint, then ``oMf = oMi · iMf`` with each frame's constant placement).

    Parameters
    ----------
    model : pin.Model
    spec : tuple of Target
        Points first or not: the rows of the ``points`` and ``axes`` arrays passed to
        :meth:`solve` follow the order of the point and of the axes targets in ``spec``.
    axis_length_m : float
        ℓ, as :func:`gaitlib.motion.consistency.solve_consistency`.
    """

    def __init__(self, model: pin.Model, spec: tuple[Target, ...], *, axis_length_m: float = 0.1,
                 damping: float = 1e-10) -> None:
        self.model = model
        self.data = model.createData()
        pts = [t for t in spec if t.kind == "point"]
        axs = [t for t in spec if t.kind == "axes"]
        for t in spec:
            if model.getFrameId(t.frame) >= model.nframes:
                raise StreamError(f"model {model.name!r} has no frame {t.frame!r} (target {t.source})")
        self._fid_pt = [model.getFrameId(t.frame) for t in pts]
        self._fid_ax = [model.getFrameId(t.frame) for t in axs]
        # each target frame as (its joint, its constant placement in that joint): oMf = oMi · iMf
        frames = [model.frames[f] for f in self._fid_pt + self._fid_ax]
        self._joints = sorted({f.parentJoint for f in frames})
        slot = {j: k for k, j in enumerate(self._joints)}
        self._slot_pt = np.array([slot[model.frames[f].parentJoint] for f in self._fid_pt])
        self._slot_ax = np.array([slot[model.frames[f].parentJoint] for f in self._fid_ax])
        self._p_pt = np.array([model.frames[f].placement.translation for f in self._fid_pt])[:, :, None]
        self._R_ax = np.array([model.frames[f].placement.rotation for f in self._fid_ax])
        self._sw_pt = np.sqrt([t.weight for t in pts])[:, None]
        self._sw_ax = np.sqrt([t.weight for t in axs])[:, None]
        self._mask_pt = self._support_masks(self._fid_pt)
        self._mask_ax = self._support_masks(self._fid_ax)
        self.axis_length_m = float(axis_length_m)
        self._sw_ax_l = self.axis_length_m * self._sw_ax
        self._damp = damping * np.eye(model.nv)

    def _support_masks(self, fids: list[int]) -> np.ndarray:
        """(n, 1, nv) 0/1: the velocity columns of the joints between the root and each frame."""
        m = np.zeros((len(fids), 1, self.model.nv))
        for i, f in enumerate(fids):
            for j in self.model.supports[self.model.frames[f].parentJoint]:
                if j > 0:
                    jm = self.model.joints[j]
                    m[i, 0, jm.idx_v:jm.idx_v + jm.nv] = 1.0
        return m

    def step(self, q: np.ndarray, points: np.ndarray, axes: np.ndarray) -> np.ndarray:
        """One Gauss–Newton step Δq (nv,) from ``q`` towards the targets (NaN targets: zero weight)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)
        J = data.J
        Jv, Jw = J[:3], J[3:]
        H = np.array([data.oMi[j].homogeneous for j in self._joints])
        Rj, tj = H[:, :3, :3], H[:, :3, 3]
        P = np.matmul(Rj[self._slot_pt], self._p_pt)[:, :, 0] + tj[self._slot_pt]
        Rm = np.matmul(Rj[self._slot_ax], self._R_ax)
        r_pt = P - points
        skew = (P @ _SKEW).reshape(-1, 3, 3)  # [p]ₓ of every point
        J_pt = (Jv - np.matmul(skew, Jw)) * self._mask_pt  # J_v − [p]ₓ J_ω on the supporting joints
        Rerr = np.matmul(axes.transpose(0, 2, 1), Rm)
        ok_ax = np.isfinite(Rerr).all(axis=(1, 2))
        if ok_ax.all():
            r_ax = np.array([pin.log3(E) for E in Rerr])
            Jl = np.array([pin.Jlog3(E) for E in Rerr])
        else:
            r_ax = np.zeros((len(Rm), 3))
            Jl = np.zeros((len(Rm), 3, 3))
            for i in np.flatnonzero(ok_ax):
                r_ax[i] = pin.log3(Rerr[i])
                Jl[i] = pin.Jlog3(Rerr[i])
        J_ax = np.matmul(Jl, np.matmul(Rm.transpose(0, 2, 1), Jw)) * self._mask_ax
        ok_pt = np.isfinite(r_pt).all(axis=1)
        if ok_pt.all():
            w_pt = self._sw_pt
        else:
            w_pt = self._sw_pt * ok_pt[:, None]
            r_pt = np.where(ok_pt[:, None], r_pt, 0.0)
        w_ax = self._sw_ax_l * ok_ax[:, None]
        r = np.concatenate([(w_pt * r_pt).ravel(), (w_ax * r_ax).ravel()])
        Jall = np.concatenate([(w_pt[:, :, None] * J_pt).reshape(-1, model.nv),
                               (w_ax[:, :, None] * J_ax).reshape(-1, model.nv)])
        _, dq, info = _posv(Jall.T @ Jall + self._damp, -(Jall.T @ r))
        if info != 0:
            raise StreamError(f"consistency step: normal matrix not positive definite (LAPACK info {info})")
        return dq

    def solve(self, q0: np.ndarray, points: np.ndarray, axes: np.ndarray, *, min_steps: int = 1,
              step_tol: float = 1e-3, tol: float = 1e-8, max_steps: int = 50) -> tuple[np.ndarray, int]:
        """Gauss–Newton from ``q0``: at least ``min_steps`` steps, then on while the last
        step exceeded ``step_tol`` (a jump), until a step is below ``tol`` or ``max_steps``.

        Returns
        -------
        q : ndarray (nq,), steps : int
        """
        q = q0
        for k in range(1, max_steps + 1):
            dq = self.step(q, points, axes)
            q = pin.integrate(self.model, q, dq)
            size = float(np.sqrt(dq @ dq))
            if size < tol or (k >= min_steps and size < step_tol):
                return q, k
        return q, max_steps


# ------------------------------------------------------------- 3.–5. z and the state from z
class _StateMap:
    """(q, v, a) from z, ż, z̈ of one frame (precomputed joint layout; see
    :func:`state_from_independent_frame`). Plain float arithmetic: for eight 3×3 rotations
    it is several times cheaper than NumPy calls on tiny arrays."""

    def __init__(self, model: pin.Model) -> None:
        if model.joints[1].nq != 7 or any(model.joints[j].nq != 4 for j in range(2, model.njoints)):
            raise StreamError(f"model {model.name!r}: the stream needs a free-flyer root and spherical joints")
        self.model = model
        self.nseg = model.njoints - 1
        # segment c is joint c + 1; the root's parent is the lab (-1)
        self.parent = [-1] + [model.parents[j] - 1 for j in range(2, model.njoints)]
        self.iq = [3] + [model.joints[j].idx_q for j in range(2, model.njoints)]
        self.iv = [3] + [model.joints[j].idx_v for j in range(2, model.njoints)]

    def __call__(self, z: np.ndarray, zd: np.ndarray, zdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cos, sin = math.cos, math.sin
        zl, zdl, zddl = z.tolist(), zd.tolist(), zdd.tolist()
        Rs, Ws, Wds = [], [], []
        for c in range(self.nseg):
            i = 3 + 3 * c
            al, be, ga = zl[i:i + 3]
            dal, dbe, dga = zdl[i:i + 3]
            ddal, ddbe, ddga = zddl[i:i + 3]
            ca, sa, cb, sb, cg, sg = cos(al), sin(al), cos(be), sin(be), cos(ga), sin(ga)
            sbsa, sbca, cbcg, cbsg = sb * sa, sb * ca, cb * cg, cb * sg
            # S = Sγ·Sβ·Sα (Eqs. 3.18–3.19), row-major
            Rs.append((cbcg, cg * sbsa - sg * ca, cg * sbca + sg * sa,
                       cbsg, sg * sbsa + cg * ca, sg * sbca - cg * sa,
                       -sb, cb * sa, cb * ca))
            # ω = T θ̇ (Eq. 3.93, lab axes) and ω̇ = T θ̈ + Ṫ θ̇ (Ṫ in closed form)
            Ws.append((cbcg * dal - sg * dbe, cbsg * dal + cg * dbe, dga - sb * dal))
            Wds.append((cbcg * ddal - sg * ddbe - (sb * cg * dbe + cbsg * dga) * dal - cg * dga * dbe,
                        cbsg * ddal + cg * ddbe + (cbcg * dga - sb * sg * dbe) * dal - sg * dga * dbe,
                        ddga - sb * ddal - cb * dbe * dal))
        model = self.model
        q = [0.0] * model.nq
        v = [0.0] * model.nv
        a = [0.0] * model.nv
        for c in range(self.nseg):
            R, w, wd, p = Rs[c], Ws[c], Wds[c], self.parent[c]
            if p < 0:
                Rr, dw, ddw = R, w, wd
            else:  # joint rotation R_pᵀ R_c; R_cᵀ(ω_c − ω_p); R_cᵀ(ω̇_c − ω̇_p + ω_c × ω_p)
                P, wp, wdp = Rs[p], Ws[p], Wds[p]
                p0, p1, p2, p3, p4, p5, p6, p7, p8 = P
                r0, r1, r2, r3, r4, r5, r6, r7, r8 = R
                Rr = (p0 * r0 + p3 * r3 + p6 * r6, p0 * r1 + p3 * r4 + p6 * r7, p0 * r2 + p3 * r5 + p6 * r8,
                      p1 * r0 + p4 * r3 + p7 * r6, p1 * r1 + p4 * r4 + p7 * r7, p1 * r2 + p4 * r5 + p7 * r8,
                      p2 * r0 + p5 * r3 + p8 * r6, p2 * r1 + p5 * r4 + p8 * r7, p2 * r2 + p5 * r5 + p8 * r8)
                dw = (w[0] - wp[0], w[1] - wp[1], w[2] - wp[2])
                ddw = (wd[0] - wdp[0] + w[1] * wp[2] - w[2] * wp[1],
                       wd[1] - wdp[1] + w[2] * wp[0] - w[0] * wp[2],
                       wd[2] - wdp[2] + w[0] * wp[1] - w[1] * wp[0])
            iq, iv = self.iq[c], self.iv[c]
            q[iq:iq + 4] = _quaternion(Rr)
            v[iv:iv + 3] = (R[0] * dw[0] + R[3] * dw[1] + R[6] * dw[2], R[1] * dw[0] + R[4] * dw[1] + R[7] * dw[2],
                            R[2] * dw[0] + R[5] * dw[1] + R[8] * dw[2])
            a[iv:iv + 3] = (R[0] * ddw[0] + R[3] * ddw[1] + R[6] * ddw[2],
                            R[1] * ddw[0] + R[4] * ddw[1] + R[7] * ddw[2],
                            R[2] * ddw[0] + R[5] * ddw[1] + R[8] * ddw[2])
        # free-flyer root: v = [Rᵀṗ, Rᵀω], a = [Rᵀp̈ − (Rᵀω) × (Rᵀṗ), Rᵀω̇]
        R = Rs[0]
        q[0:3] = zl[0:3]
        pd, pdd = zdl[0:3], zddl[0:3]
        vl = (R[0] * pd[0] + R[3] * pd[1] + R[6] * pd[2], R[1] * pd[0] + R[4] * pd[1] + R[7] * pd[2],
              R[2] * pd[0] + R[5] * pd[1] + R[8] * pd[2])
        wl = v[3:6]
        v[0:3] = vl
        a[0:3] = (R[0] * pdd[0] + R[3] * pdd[1] + R[6] * pdd[2] - (wl[1] * vl[2] - wl[2] * vl[1]),
                  R[1] * pdd[0] + R[4] * pdd[1] + R[7] * pdd[2] - (wl[2] * vl[0] - wl[0] * vl[2]),
                  R[2] * pdd[0] + R[5] * pdd[1] + R[8] * pdd[2] - (wl[0] * vl[1] - wl[1] * vl[0]))
        return np.array(q), np.array(v), np.array(a)


def _quaternion(R: tuple) -> tuple:
    """Unit quaternion (x, y, z, w), Pinocchio's storage order, of a row-major rotation:
    ``w = ½√(1 + tr R)``, ``(x, y, z) = (R₂₁ − R₁₂, R₀₂ − R₂₀, R₁₀ − R₀₁)/(4w)`` where
    ``1 + tr R`` is not small, Pinocchio (Eigen) elsewhere."""
    tr1 = 1.0 + R[0] + R[4] + R[8]
    if tr1 < 0.1:
        return tuple(pin.Quaternion(np.array(R).reshape(3, 3)).coeffs())
    w = 0.5 * math.sqrt(tr1)
    k = 0.25 / w
    return ((R[7] - R[5]) * k, (R[2] - R[6]) * k, (R[3] - R[1]) * k, w)


def state_from_independent_frame(model: pin.Model, z: np.ndarray, zd: np.ndarray, zdd: np.ndarray
                                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pinocchio (q, v, a) of one frame from z, ż, z̈ (Section 4.3.2; Eqs. 3.18–3.19, 3.92–3.93).

    The one-frame form of :func:`gaitlib.motion.coordinates.state_from_independent`, with the same
    formulas (free-flyer root ``v = [Rᵀṗ, Rᵀω]``, ``a = [Rᵀp̈ − (Rᵀω) × (Rᵀṗ), Rᵀω̇]``;
    spherical joint ``v = R_cᵀ(ω_c − ω_p)``, ``a = R_cᵀ(ω̇_c − ω̇_p + ω_c × ω_p)``), except
    that ``ω̇ = T θ̈ + Ṫ θ̇`` uses Ṫ in closed form instead of a central difference.

    Parameters
    ----------
    z, zd, zdd : ndarray, shape (3 + 3·n_segments,)

    Returns
    -------
    q (nq,), v (nv,), a (nv,)
    """
    return _StateMap(model)(np.asarray(z, float), np.asarray(zd, float), np.asarray(zdd, float))


# ----------------------------------------------------------------------------- 6. sharing
def cfp_two_plates_frame(total: np.ndarray, trailing: np.ndarray, leading: np.ndarray, t_s: float, t_h_s: float,
                         t_t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Corrected force plates with both plates for one frame, Eq. (4.8).

    Each wrench is a 6-vector ``[F (N), M (N·m)]``, lab axes, all moments about one common
    point. With ``ε = G̃ − G_FP1 − G_FP2`` and ``s = (t − t_h)/(t_t − t_h)`` clipped to
    [0, 1]: ``G1 = G_FP1 + (1 − s) ε`` (trailing foot), ``G2 = G_FP2 + s ε`` (leading foot)
    — the one-frame form of :func:`gaitlib.kinetics.sharing.share_cfp_two_plates`.

    Returns
    -------
    trailing, leading : ndarray (6,)
    """
    if not t_t_s > t_h_s:
        raise StreamError(f"double support must have t_t > t_h (got {t_h_s}, {t_t_s})")
    s = min(max((t_s - t_h_s) / (t_t_s - t_h_s), 0.0), 1.0)
    eps = total - trailing - leading
    return trailing + (1.0 - s) * eps, leading + s * eps


# ------------------------------------------------------------------------------ the stream
@dataclass(frozen=True)
class StreamFrame:
    """One output of :meth:`StreamingIDA.push`.

    Attributes
    ----------
    frame : int
        Index (in the stream) of the frame these torques belong to: the frame pushed
        ``lag_frames`` pushes ago.
    t_s : float
        Its time.
    tau : ndarray, shape (nv,)
        Joint torques (Appendix B; root entries: the wrench left at the pelvis), N·m; NaN when
        neither plate is loaded.
    phase : str
        ``"single_left"``, ``"single_right"``, ``"double"`` or ``"none"``.
    compute_s : float
        Wall time the push took, s.
    cpu_s : float
        CPU time of this thread during the push, s (the wall time less the time the
        scheduler gave the core to other processes).
    stage_s : ndarray, shape (len(STAGES),)
        Its split over :data:`STAGES`, s.
    gn_steps : int
        Gauss–Newton steps of the newest frame's consistency solve.
    """

    frame: int
    t_s: float
    tau: np.ndarray
    phase: str
    compute_s: float
    cpu_s: float
    stage_s: np.ndarray
    gn_steps: int


#: Calibration window at the start of a trial, s (about three strides: the calibrated filter's
#: worst joint is 4.6 % of its range with 3 s and 5.0 % with 2 s on the real trial).
CALIBRATION_WINDOW_S = 3.0
#: Past span of the calibrated filter, s (20 frames at 100 Hz: within 0.3 percentage points of
#: the best of 5–30 frames on the real trial, ``benchmarks/realtime.py``).
CALIBRATED_PAST_S = 0.2
#: Span at each end of the calibration window left out of the filter's fit (the end effects
#: of SSA and the splines), s.
CALIBRATION_TRIM_S = 0.15


def _calibrated_weights(window: Trial, subject: SubjectModel, smoothed, *, lag_frames: int,
                        past_frames: int) -> np.ndarray:
    """The calibrated filter of :meth:`StreamingIDA.from_calibration`: the coordinates the
    stream will see (consistency on the window's unfiltered markers) against the offline
    smoothing of the window (``smoothed``: the consistency on its SSA-filtered markers,
    then :func:`gaitlib.motion.coordinates.smooth_coordinates`)."""
    from gaitlib.motion.coordinates import smooth_coordinates

    model = subject.model
    raw_targets, _ = joint_targets(window, filter="none")
    raw = solve_consistency(model, raw_targets, subject.targets)
    z_raw = independent_coordinates(model, raw.q)
    z_ref = independent_coordinates(model, smoothed.q)
    # both histories are unwrapped from their own first frame: align the branches
    z_raw[:, 3:] += 2.0 * np.pi * np.round(np.nanmean(z_ref[:, 3:] - z_raw[:, 3:], axis=0) / (2.0 * np.pi))
    # frames whose pose is held, not measured (a marker missing), teach the filter nothing
    missing = np.zeros(len(z_raw), dtype=bool)
    for t in subject.targets:
        source = raw_targets.points if t.kind == "point" else raw_targets.axes
        missing |= ~np.isfinite(source[t.source]).reshape(len(z_raw), -1).all(axis=1)
    z_raw[missing | raw.undetermined_frames] = np.nan
    t = window.time_s
    ok = np.isfinite(z_ref).all(axis=1)
    if not ok.all():
        raise StreamError(f"{window.path}: calibration window has {int((~ok).sum())} frames without a "
                          "consistent pose; use filter='local_fit' or another window")
    spline = smooth_coordinates(t, z_ref)
    ref = (spline.position(t), spline.velocity(t), spline.acceleration(t))
    return calibrated_filter_weights(z_raw, ref, 1.0 / window.marker_rate_hz, lag_frames=lag_frames,
                                     past_frames=past_frames,
                                     trim_frames=int(round(CALIBRATION_TRIM_S * window.marker_rate_hz)))


class StreamingIDA:
    """Joint torques frame by frame, ``lag_frames`` frames behind the newest frame.

    The support phases come from the plates: a foot is on the ground when a plate it owns is
    loaded. The sharing is therefore right only while every foot in contact stands on a plate
    (a treadmill with a belt per foot, or the plated part of a walkway); a foot on the floor
    between plates counts as in the air.

    Parameters
    ----------
    subject : SubjectModel
        The subject's trial model (e.g. fitted by :meth:`from_calibration`).
    template : Trial
        A trial of the same session: its marker labels (the order of the markers in each
        pushed frame), frame rate, subject data (height, for the rules of the marker set),
        lab axes and plates (their origins, the points the pushed moments are about).
        Only this metadata is used, none of its samples.
    plate_of_side : dict, optional
        ``{"left": plate_index, "right": plate_index}``: the plate (position in the pushed
        plate list) under each foot (split-belt treadmill: one belt per foot). Needed with
        ``plate_owner="plate"``; with ``"cop"`` (default) each loaded plate is given to a foot
        frame by frame and the map is not used (e.g. a walkway of several plates).
    lag_frames : int
        k: frames after the output frame in the local fit; the output lags the input by
        exactly k frames.
    past_frames : int, optional
        Frames before the output frame in the local fit (default ``lag_frames``: centred).
    order : int
        Polynomial order of the local fit.
    acc_past_frames, acc_order : int, optional
        Past frames and order of a separate local fit for the second derivative (default:
        the same fit; :func:`local_fit_weights`). The lag stays ``lag_frames``.
    filter_weights : ndarray, optional
        The filter itself, in place of the local fit (then ``past_frames``, ``order`` and
        ``acc_*`` are not used): shape (3, W), one filter for every coordinate, or
        (n_coordinates, 3, W), one per coordinate (:func:`calibrated_filter_weights`, what
        :meth:`from_calibration` fits by default); W − 1 − ``lag_frames`` past samples.
    threshold_N : float
        Vertical plate force above which a foot is on the ground, N.
    double_support_s : float
        Prior duration of a double support (predicts the toe off of Eq. 4.8) until one
        has been seen, s.
    gn_steps : int
        Gauss–Newton steps of the consistency per frame from the predicted start
        (:meth:`FrameConsistency.solve`; more when a step exceeds ``gn_step_tol``).
    gn_step_tol : float
        Step size (norm of Δq, m and rad) below which no further step is taken.
    protocol : ResolvedProtocol, optional
        The marker protocol, with the model builder the subject was built with (its rule
        parameters depend on it, as in :func:`gaitlib.motion.markers.joint_targets`); default:
        detected from the template's labels, with the protocol's own builder.
    plate_owner : {"cop", "plate"}
        Which foot a loaded plate carries: ``"cop"``, the foot nearest to the plate's centre
        of pressure in that frame (a foot across the belt gap loads both belts of a
        split-belt treadmill); ``"plate"``, always the foot of ``plate_of_side``.
    """

    def __init__(self, subject: SubjectModel, template: Trial, *, plate_of_side: dict[str, int] | None = None,
                 lag_frames: int = 5, past_frames: int | None = None, order: int = 3,
                 acc_past_frames: int | None = None, acc_order: int | None = None,
                 filter_weights: np.ndarray | None = None, threshold_N: float = 20.0,
                 double_support_s: float = 0.12, gn_steps: int = 1, gn_step_tol: float = 0.05,
                 protocol: ResolvedProtocol | None = None, plate_owner: str = "cop") -> None:
        if plate_owner not in ("cop", "plate"):
            raise StreamError(f"plate_owner must be 'cop' or 'plate', got {plate_owner!r}")
        if plate_of_side is None and plate_owner == "plate":
            raise StreamError("plate_owner='plate' needs plate_of_side ({'left': plate, 'right': plate})")
        if plate_of_side is not None and (
                set(plate_of_side) != set(SIDES)
                or not all(0 <= i < len(template.plates) for i in plate_of_side.values())):
            raise StreamError(f"plate_of_side must map 'left' and 'right' to plates 0…{len(template.plates) - 1} "
                              f"of {template.path}, got {plate_of_side}")
        if int(gn_steps) < 1:
            raise StreamError(f"gn_steps must be ≥ 1, got {gn_steps}")
        self.subject = subject
        self.model = model = subject.model
        self.labels = tuple(template.labels)
        self.rate_hz = float(template.marker_rate_hz)
        self.lag_frames = int(lag_frames)
        self.past_frames = self.lag_frames if past_frames is None else int(past_frames)
        self.order = int(order)
        self.plate_of_side = None if plate_of_side is None else dict(plate_of_side)
        self.plate_owner = plate_owner
        self._side_of_plate = {i: s for s, i in (self.plate_of_side or {}).items()}
        self.plate_origins_m = [np.asarray(p.origin_m, float) for p in template.plates]
        self._surface_dz_m = [float(p.centre_m[2] - p.origin_m[2]) for p in template.plates]
        self._plate_xy = [(float(o[0]), float(o[1])) for o in self.plate_origins_m]
        self._plate_placement = [pin.SE3(np.eye(3), o) for o in self.plate_origins_m]
        self.threshold_N = float(threshold_N)
        self.gn_steps = int(gn_steps)
        self.gn_step_tol = float(gn_step_tol)
        self.acc_past_frames = self.past_frames if acc_past_frames is None else int(acc_past_frames)
        self.acc_order = self.order if acc_order is None else int(acc_order)
        nz = 3 + 3 * (model.njoints - 1)
        if filter_weights is None:
            self.weights = local_fit_weights(self.lag_frames, 1.0 / self.rate_hz, past_frames=self.past_frames,
                                             order=self.order, acc_past_frames=self.acc_past_frames,
                                             acc_order=self.acc_order)
        else:
            self.weights = np.array(filter_weights, dtype=float)
            shape = self.weights.shape
            if not ((len(shape) == 2 and shape[0] == 3) or (len(shape) == 3 and shape[:2] == (nz, 3))) \
                    or shape[-1] < self.lag_frames + 1 or not np.isfinite(self.weights).all():
                raise StreamError(f"filter_weights must be finite, (3, W) or ({nz}, 3, W) with W > lag_frames = "
                                  f"{self.lag_frames}, got shape {shape}")
            self.past_frames = self.acc_past_frames = shape[-1] - 1 - self.lag_frames
        self.window = W = self.weights.shape[-1]
        # weights for the circular buffer, when the oldest frame is in slot s: _rotated[s] @ Z (one
        # filter) or (_rotated[s] * Zᵀ).sum(-1) (one per coordinate, _rotated (W, 3, nz, W))
        self._per_coordinate = self.weights.ndim == 3
        per = np.moveaxis(self.weights, 0, 1) if self._per_coordinate else self.weights
        self._rotated = np.zeros((W,) + per.shape)
        for s in range(W):
            self._rotated[s][..., (s + np.arange(W)) % W] = per
        self._ds_prior_s = float(double_support_s)
        self._ds_durations: list[float] = [self._ds_prior_s]
        self._ds_median_s = self._ds_prior_s
        # compiled per-frame stages
        template0 = replace(template, markers_m=template.markers_m[:1], plates=(), events=())
        resolved = resolve_protocol(template0) if protocol is None else protocol
        lumbar_dz = None if subject.geometry is None else float(subject.geometry.pelvis_height_m)
        index = {mid: self.labels.index(lab) for mid, lab in resolved.label_of.items()}
        self.rules = FrameRules(resolved.markerset, index, _rule_parameters(resolved, template0, lumbar_dz_m=lumbar_dz),
                                subject.targets)
        self.consistency = FrameConsistency(model, subject.targets)
        self._state = _StateMap(model)
        self._data = model.createData()
        self._foot_frames = {s: self._foot_segment(model, s) for s in SIDES}
        self._foot_joint = {s: model.getJointId(FOOT_JOINT[s]) for s in SIDES}
        self._fext = pin.StdVec_Force()
        for _ in range(model.njoints):
            self._fext.append(pin.Force.Zero())
        self._root_q0 = None
        self.reset()

    @staticmethod
    def _foot_segment(model: pin.Model, side: str) -> tuple[int, int]:
        """Frames whose horizontal segment stands for the foot when plates are given to feet:
        heel and toe points (``E_heel_<s>``, ``E_toe_<s>``, the trial template), else the
        ankle and forefoot joint centres (``J_ankle_<s>``, ``J_forefoot_<s>``, measured models),
        else, for any model with the foot joint :data:`gaitlib.kinetics.inverse_dynamics.FOOT_JOINT` (e.g. a
        hindfoot + forefoot), that joint's frame and the operational frame of its subtree
        farthest from it in the reference posture (the toe end)."""
        for names in ((f"E_heel_{side[0]}", f"E_toe_{side[0]}"), (ANKLE_FRAME[side], f"J_forefoot_{side[0]}")):
            ids = tuple(model.getFrameId(n) for n in names)
            if max(ids) < model.nframes:
                return ids
        jid = model.getJointId(FOOT_JOINT[side])
        if jid >= model.njoints:
            raise StreamError(f"model {model.name!r} has no foot joint {FOOT_JOINT[side]!r} for the {side} foot")
        subtree = set(model.subtrees[jid])
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        ankle = data.oMi[jid].translation
        ops = [f for f in range(model.nframes) if model.frames[f].type == pin.FrameType.OP_FRAME
               and model.frames[f].parentJoint in subtree]
        if not ops:
            raise StreamError(f"model {model.name!r} has no points on its {side} foot to place the plates by")
        toe = max(ops, key=lambda f: float(np.linalg.norm(data.oMf[f].translation - ankle)))
        return model.getFrameId(model.names[jid], pin.FrameType.JOINT), toe

    @property
    def lag_s(self) -> float:
        """The algorithmic lag, s: ``lag_frames / rate_hz``."""
        return self.lag_frames / self.rate_hz

    def reset(self) -> None:
        """Forget the stream (keep the subject and the double-support durations)."""
        self._q: np.ndarray | None = None
        self._q_prev: np.ndarray | None = None
        self._z_prev: np.ndarray | None = None
        nz = 3 + 3 * (self.model.njoints - 1)
        self._Z = np.zeros((self.window, nz))
        self._ZT = self._Z.T  # a view: the buffer coordinate-major
        self._plates: list = [None] * self.window
        self._n = 0
        self._contact = {s: False for s in SIDES}
        self._strike_s = {s: -np.inf for s in SIDES}
        self._in_double: float | None = None  # strike time of the leading foot

    # ------------------------------------------------------------------------- building
    @classmethod
    def from_calibration(cls, trial: Trial, *, window_s: float = CALIBRATION_WINDOW_S, filter: str = "calibrated",
                         plate_of_side: dict[str, int] | None = None, **options) -> StreamingIDA:
        """A stream for the subject of ``trial``, calibrated on its first ``window_s`` s.

        The subject model is fitted (:func:`gaitlib.body.subject.fit_subject_model`) on the
        markers of that window only; each plate is given to the foot whose ankle is, on
        average over the window's loaded frames, laterally nearest to the plate's centre;
        the double supports of the window (both plates above the threshold) give the first
        prediction of their duration. Nothing after the window is used. ``plate_of_side``
        given is taken as it is; when the feet do not each have a plate of their own (both
        nearest to the same one: a walkway), the stream runs without the map if its
        ``plate_owner`` is ``"cop"`` (the default) and the double-support prior keeps its
        default.

        ``filter`` chooses the stream's filter of z: ``"calibrated"`` (default) fits one
        lagged filter per coordinate to the offline smoothing of the same window
        (:func:`calibrated_filter_weights` against SSA + splines,
        :func:`gaitlib.motion.coordinates.smooth_coordinates`; ``past_frames`` default
        :data:`CALIBRATED_PAST_S` × rate, the window's first and last
        :data:`CALIBRATION_TRIM_S` left out); ``"local_fit"``, the local polynomial fit of
        ``past_frames``/``order`` (:func:`local_fit_weights`), which needs no motion in the
        window (e.g. a static trial).
        """
        if filter not in ("calibrated", "local_fit"):
            raise StreamError(f"filter must be 'calibrated' or 'local_fit', got {filter!r}")
        rate = trial.marker_rate_hz
        n = int(round(window_s * rate))
        if n < 20 or n > trial.n_frames:
            raise StreamError(f"{trial.path}: calibration window of {window_s} s ({n} frames) does not fit "
                              f"the trial's {trial.n_frames} frames (need ≥ 20); choose another window "
                              "(window_s, gaitlib stream --window)")
        if len(trial.plates) < 2:
            raise StreamError(f"{trial.path}: streaming CFP needs at least two force plates (one under each foot "
                              f"in double support), found {len(trial.plates)}")
        window = replace(trial, markers_m=trial.markers_m[:n], plates=(), events=())
        targets, centres = joint_targets(window, reference_m=trial.reference_point_m, axes=trial.reference_axes)  # filtered as offline
        subject = fit_subject_model(window, targets, centres)
        cons = solve_consistency(subject.model, targets, subject.targets)
        low = trial.plates_at_marker_rate()
        thr = options.get("threshold_N", 20.0)
        if plate_of_side is None:
            ankle_y = {s: frame_positions(subject.model, cons.q, ANKLE_FRAME[s])[:, 1] for s in SIDES}
            nearest = {}
            for side in SIDES:
                dist = []
                for p in low:
                    loaded = p.force_N[:n, 2] > thr
                    dist.append(np.abs(ankle_y[side][loaded] - p.centre_m[1]).mean() if loaded.any() else np.inf)
                nearest[side] = int(np.argmin(dist))
            if len(set(nearest.values())) == 2:
                plate_of_side = nearest
            elif options.get("plate_owner", "cop") == "plate":
                raise StreamError(f"{trial.path}: both feet were nearest to plate {nearest['left']} in the "
                                  "calibration window; pass plate_of_side, or use plate_owner='cop'")
        if plate_of_side is not None:
            both = np.all([low[plate_of_side[s]].force_N[:n, 2] > thr for s in SIDES], axis=0)
            durations = [(b - a) / rate for a, b in _runs(both) if a > 0 and b < n]
            if durations:
                options.setdefault("double_support_s", float(np.median(durations)))
        if filter == "calibrated" and options.get("filter_weights") is None:
            past = options.pop("past_frames", None)
            options["filter_weights"] = _calibrated_weights(
                window, subject, cons, lag_frames=int(options.get("lag_frames", 5)),
                past_frames=int(round(CALIBRATED_PAST_S * rate)) if past is None else int(past))
        return cls(subject, trial, plate_of_side=plate_of_side, **options)

    # -------------------------------------------------------------------------- streaming
    def _predicted_q(self, points: np.ndarray) -> np.ndarray:
        """Start of this frame's solve: constant-velocity extrapolation of the last two
        solutions on the configuration manifold; the reference posture at the root target
        for the first frame."""
        if self._q is None:
            q0 = pin.neutral(self.model)
            q0[:3] = points[0] if np.isfinite(points[0]).all() else 0.0
            return q0
        if self._q_prev is None:
            return self._q
        return pin.integrate(self.model, self._q, pin.difference(self.model, self._q_prev, self._q))

    def _z_of(self, q: np.ndarray) -> list[float]:
        """Independent coordinates of one configuration (Section 4.3.2, as
        :func:`gaitlib.motion.coordinates.independent_coordinates` with the closed form of
        :func:`gaitlib.core.rotations.angles_from_rotation`), angles unwrapped against the previous frame."""
        data = self._data
        pin.forwardKinematics(self.model, data, q)
        rots = np.array([data.oMi[j].rotation for j in range(1, self.model.njoints)]).reshape(-1, 9).tolist()
        z = data.oMi[1].translation.tolist()
        asin, atan2, hypot = math.asin, math.atan2, math.hypot
        # S = Sγ·Sβ·Sα: β = asin(−S₂₀), α = atan2(S₂₁, S₂₂), γ = atan2(S₁₀, S₀₀)
        for r in rots:
            beta = asin(min(max(-r[6], -1.0), 1.0))
            if hypot(r[0], r[3]) > 1e-9:
                z += (atan2(r[7], r[8]), beta, atan2(r[3], r[0]))
            else:
                z += (0.0, beta, atan2(-r[1], r[4]))
        prev = self._z_prev
        if prev is not None:
            two_pi, pi = 2.0 * math.pi, math.pi
            for i in range(3, len(z)):
                z[i] = prev[i] + (z[i] - prev[i] + pi) % two_pi - pi
        return z

    def push(self, markers_m: np.ndarray, plates: list[tuple[np.ndarray, np.ndarray]]) -> StreamFrame | None:
        """Feed one frame; return the torques of the frame ``lag_frames`` back (None while
        the window fills).

        Parameters
        ----------
        markers_m : ndarray, shape (n_markers, 3)
            This frame's markers, lab frame, m, in the order of ``marker_labels``.
        plates : list of (force_N (3,), moment_Nm (3,))
            Each plate's wrench on the subject in this frame (the mean of its analog samples
            over the frame), moment about the plate's origin, lab frame.
        """
        c0 = time.thread_time()
        t0 = time.perf_counter()
        markers_m = np.asarray(markers_m, float)
        if markers_m.shape != (len(self.labels), 3):
            raise StreamError(f"frame {self._n}: markers must be ({len(self.labels)}, 3), got {markers_m.shape}")
        if len(plates) != len(self.plate_origins_m):
            raise StreamError(f"frame {self._n}: expected {len(self.plate_origins_m)} plates, got {len(plates)}")
        try:
            points, axes = self.rules(markers_m)
        except StreamError as exc:
            raise StreamError(f"frame {self._n}: {exc}") from None
        t1 = time.perf_counter()
        if self._q is None:  # first frame: converge from the reference posture
            q, steps = self.consistency.solve(self._predicted_q(points), points, axes, min_steps=50,
                                              step_tol=0.0)
        else:
            q, steps = self.consistency.solve(self._predicted_q(points), points, axes, min_steps=self.gn_steps,
                                              step_tol=self.gn_step_tol)
        self._q_prev, self._q = self._q, q
        t2 = time.perf_counter()
        z = self._z_of(q)
        self._z_prev = z
        tz = time.perf_counter()
        W = self.window
        slot = self._n % W
        self._Z[slot] = z
        self._plates[slot] = [(np.asarray(f, float), np.asarray(m, float)) for f, m in plates]
        self._n += 1
        if self._n < W:
            return None
        frame = self._n - 1 - self.lag_frames
        tc = frame / self.rate_hz
        if self._per_coordinate:  # oldest frame is in slot n % W
            zc, zd, zdd = (self._rotated[self._n % W] * self._ZT).sum(axis=-1)
        else:
            zc, zd, zdd = self._rotated[self._n % W] @ self._Z
        qc, vc, ac = self._state(zc, zd, zdd)
        t3 = time.perf_counter()
        model, data = self.model, self._data
        pin.forwardKinematics(model, data, qc)  # joint placements at qc (rnea does not store them)
        tau0 = pin.rnea(model, data, qc, vc, ac)
        # G̃ (Eq. 4.6): the root's spatial force, moved to the lab origin in lab axes
        total = data.oMi[1].act(pin.Force(tau0[:6])).vector
        t4 = time.perf_counter()
        feet, phase = self._share(total, self._plates[frame % W], tc)
        if feet is None:
            tau = np.full(model.nv, np.nan)
        else:  # Appendix B: rnea with each foot's wrench, in its joint's frame, as external force
            fext = self._fext
            for s in SIDES:
                j = self._foot_joint[s]
                fext[j] = data.oMi[j].actInv(pin.Force(feet[s]))
            tau = pin.rnea(model, data, qc, vc, ac, fext).copy()
        t5 = time.perf_counter()
        stages = np.array([t1 - t0, t2 - t1, tz - t2, t3 - tz, t4 - t3, t5 - t4])
        return StreamFrame(frame=frame, t_s=tc, tau=tau, phase=phase, compute_s=t5 - t0,
                           cpu_s=time.thread_time() - c0, stage_s=stages, gn_steps=steps)

    def _plate_owner(self, i: int, force: list, moment: list, feet_xy: dict) -> str:
        """The foot a loaded plate carries: the one whose foot segment (heel–toe, or
        ankle–forefoot: :meth:`_foot_segment`) is horizontally nearest to the plate's centre of
        pressure (a foot across the belt gap loads both
        plates, and the other foot may then be in the air)."""
        h = self._surface_dz_m[i]
        ox, oy = self._plate_xy[i]
        cop = (ox + (h * force[0] - moment[1]) / force[2], oy + (h * force[1] + moment[0]) / force[2])
        return min(SIDES, key=lambda s: _segment_distance(cop, *feet_xy[s]))

    def _share(self, total: np.ndarray, plates: list[tuple[np.ndarray, np.ndarray]], t: float):
        """Foot wrenches ``{side: [F, M about the lab origin]}`` of the frame at ``t`` from
        G̃ (``total``, same layout) and that frame's plates (step 6), and the phase; ``None``
        when no plate is loaded. Needs ``self._data`` placed at the frame's configuration."""
        thr = self.threshold_N
        loaded = [i for i, (f, _) in enumerate(plates) if f[2] > thr]
        owner = {}
        if loaded and self.plate_owner == "plate":
            owner = {i: self._side_of_plate[i] for i in loaded if i in self._side_of_plate}
            loaded = list(owner)
        elif loaded:
            model, data = self.model, self._data
            feet_xy = {s: tuple(pin.updateFramePlacement(model, data, f).translation[:2].tolist()
                                for f in self._foot_frames[s]) for s in SIDES}
            owner = {i: self._plate_owner(i, plates[i][0].tolist(), plates[i][1].tolist(), feet_xy) for i in loaded}
        on = {s: any(o == s for o in owner.values()) for s in SIDES}
        for s in SIDES:
            if on[s] and not self._contact[s]:
                self._strike_s[s] = t
            self._contact[s] = on[s]
        if on["left"] and on["right"]:
            plate = {s: np.zeros(6) for s in SIDES}
            for i in loaded:  # each foot's plates, moments moved from the plate origin to the lab's
                plate[owner[i]] += self._plate_placement[i].act(pin.Force(*plates[i])).vector
            leading = max(SIDES, key=lambda s: self._strike_s[s])
            trailing = "left" if leading == "right" else "right"
            t_h = self._strike_s[leading]
            self._in_double = t_h
            tr, ld = cfp_two_plates_frame(total, plate[trailing], plate[leading], t, t_h, t_h + self._ds_median_s)
            return {trailing: tr, leading: ld}, "double"
        if self._in_double is not None:  # a double support just ended: learn its duration
            self._ds_durations.append(t - self._in_double)
            self._ds_median_s = float(np.median(self._ds_durations))
            self._in_double = None
        if on["left"] or on["right"]:
            stance = "left" if on["left"] else "right"
            swing = "right" if stance == "left" else "left"
            return {stance: total, swing: _ZERO6}, f"single_{stance}"
        return None, "none"

    # ------------------------------------------------------------------------------ replay
    def replay(self, trial: Trial, *, realtime: bool = False, n_frames: int | None = None,
               progress: bool | None = None) -> dict[str, np.ndarray]:
        """Push the frames of ``trial`` (all, or the first ``n_frames``; its plates averaged
        over each frame) and collect the outputs; with ``realtime`` each push waits for its
        frame's time (wall clock).

        Returns
        -------
        dict
            ``frame`` (m,), ``t_s`` (m,), ``tau`` (m, nv), ``compute_s`` (m,), ``cpu_s`` (m,), ``stage_s``
            (m, len(STAGES)), ``gn_steps`` (m,) for every output, and ``phase`` (m,) strings.
        """
        low = trial.plates_at_marker_rate()
        if [p.origin_m.tolist() for p in low] != [o.tolist() for o in self.plate_origins_m]:
            raise StreamError(f"{trial.path}: its plates are not the ones this stream was built for")
        keys = ("frame", "t_s", "tau", "compute_s", "cpu_s", "phase", "stage_s", "gn_steps")
        out: dict[str, list] = {k: [] for k in keys}
        self.reset()
        n = trial.n_frames if n_frames is None else min(int(n_frames), trial.n_frames)
        gc_was_on = gc.isenabled()
        gc.disable()  # a collection pass mid-push is a latency spike; the loop makes no cycles
        try:
            self._replay_loop(trial, low, n, realtime, progress, keys, out)
        finally:
            if gc_was_on:
                gc.enable()
        result = {k: np.array(v) for k, v in out.items()}
        result["t_s"] = result["t_s"] + trial.time_s[0]
        return result

    def _replay_loop(self, trial: Trial, low, n: int, realtime: bool, progress: bool | None, keys: tuple,
                     out: dict[str, list]) -> None:
        """Push the first ``n`` frames of ``trial`` (its plates ``low`` at the marker rate),
        appending each output's ``keys`` to ``out``."""
        from tqdm import tqdm

        t0 = time.perf_counter()
        for k in tqdm(range(n), desc="stream", unit="frame", disable=None if progress is None else not progress,
                      leave=False):
            if realtime:
                wait = k / self.rate_hz - (time.perf_counter() - t0)
                if wait > 0:
                    time.sleep(wait)
            res = self.push(trial.markers_m[k], [(p.force_N[k], p.moment_Nm[k]) for p in low])
            if res is not None:
                for key in keys:
                    out[key].append(getattr(res, key))


def _segment_distance(p: tuple, a: tuple, b: tuple) -> float:
    """Distance from point p to the segment ab (2D, floats), m."""
    abx, aby = b[0] - a[0], b[1] - a[1]
    apx, apy = p[0] - a[0], p[1] - a[1]
    u = min(max((apx * abx + apy * aby) / max(abx * abx + aby * aby, 1e-12), 0.0), 1.0)
    return math.hypot(apx - u * abx, apy - u * aby)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs (end exclusive) of the True runs of a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


# ------------------------------------------------------------------------------- accuracy
def accuracy_against_offline(stream_out: dict[str, np.ndarray], offline_tau: np.ndarray,
                             model: pin.Model) -> dict[str, float]:
    """Joint-torque RMSE of a replay against the offline torques of the same frames, per
    joint component, in % of that component's range (max − min) in the offline torques,
    over the frames where both are defined.

    Returns
    -------
    dict
        ``{"<joint>_<x|y|z>": pct}`` for every non-root joint.
    """
    idx = stream_out["frame"].astype(int)
    online, offline = stream_out["tau"], offline_tau[idx]
    ok = np.isfinite(online).all(axis=1) & np.isfinite(offline).all(axis=1)
    out = {}
    for j in range(2, model.njoints):
        iv = model.joints[j].idx_v
        for k, ax in enumerate("xyz"):
            ref = offline_tau[np.isfinite(offline_tau[:, iv + k]), iv + k]
            rmse = np.sqrt(np.mean((online[ok, iv + k] - offline[ok, iv + k]) ** 2))
            out[f"{model.names[j]}_{ax}"] = float(100.0 * rmse / (ref.max() - ref.min()))
    return out


def offline_local_fit_torques(res, weights: np.ndarray, lag_frames: int) -> np.ndarray:
    """The offline chain with the stream's filter: joint torques (n_frames, nv) of the trial
    of ``res`` (a :class:`gaitlib.kinetics.pipeline.TrialIDA`, CFP) when SSA + splines are replaced
    by the stream's filter (``weights`` (3, W) or (n_coordinates, 3, W), ending ``lag_frames``
    after the output sample: :attr:`StreamingIDA.weights`, :func:`local_fit_weights`,
    :func:`calibrated_filter_weights`).

    Same subject model, phases (plate-refined events), plates and exclusions as ``res``;
    joint targets from the unfiltered markers (:func:`gaitlib.motion.markers.joint_targets`,
    ``filter="none"``), consistency converged on every frame
    (:func:`gaitlib.motion.consistency.solve_consistency`), z (Section 4.3.2), then z, ż, z̈ of
    each frame from the weights over its window (NaN where the window leaves the
    recording), :func:`gaitlib.motion.coordinates.state_from_independent`, RNEA (Eq. 4.6), CFP
    (Eq. 4.8 with the true toe offs) and Appendix B — the reference that differs from the
    stream only in what streaming itself changes (one Gauss–Newton step per frame, support
    phases and toe offs detected causally from the plates).
    """
    from numpy.lib.stride_tricks import sliding_window_view

    from gaitlib.kinetics.sharing import share_trial

    trial, model = res.trial, res.model
    W = np.asarray(weights, float)
    past = W.shape[-1] - 1 - int(lag_frames)
    targets, _ = joint_targets(trial, protocol=res.protocol, filter="none")
    cons = solve_consistency(model, targets, res.subject.targets)
    z = independent_coordinates(model, cons.q)
    n = len(z)
    frames = np.arange(past, n - lag_frames)
    windows = sliding_window_view(z, W.shape[-1], axis=0)
    fit = np.einsum("zdw,nzw->dnz" if W.ndim == 3 else "dw,nzw->dnz", W, windows)
    q, v, a = state_from_independent(model, fit[0], fit[1], fit[2])
    motion = Motion(trial.time_s[frames], q, v, a)
    ida = inverse_dynamics(model, motion)
    plates = {s: w.select(frames) for s, w in res.plates.items()}
    sharing = share_trial(ida, motion, model, plates, res.phases, method="cfp", excluded=res.excluded)
    tau = np.full((n, model.nv), np.nan)
    tau[frames] = joint_torques(model, motion, sharing.feet)
    return tau


def stream_report(trial: Trial, *, window_s: float = CALIBRATION_WINDOW_S, realtime: bool = False, n_frames: int | None = None,
                  progress: bool | None = None, offline=None, same_filter: bool = True, **options) -> dict:
    """Replay a trial through a stream calibrated on its first ``window_s`` s and compare
    it with the offline chain (:func:`gaitlib.kinetics.pipeline.run_ida`, CFP) on the same frames —
    as it is (SSA + splines), and with ``same_filter`` also with the stream's local fit in
    place of SSA + splines (:func:`offline_local_fit_torques`).

    Parameters
    ----------
    offline : TrialIDA, optional
        The offline chain's result for ``trial`` (computed when not given).

    Returns
    -------
    dict
        ``compute_ms_p50``, ``compute_ms_p99``, ``compute_ms_max`` (per push, wall time),
        ``cpu_ms_p50``, ``cpu_ms_p99`` (per push, CPU time of the thread), ``stage_ms_p50``
        ``{stage: ms}`` (median of each stage of :data:`STAGES`),
        ``gn_steps_mean``, ``lag_ms`` (the algorithmic lag), ``n_frames`` (outputs compared),
        ``torque_rmse_pct_of_range`` ``{"<joint>_<axis>": %}`` (see
        :func:`accuracy_against_offline`), ``torque_rmse_pct_of_range_max``, the same over the
        frames after the calibration window (``…_after_window``, ``…_after_window_max``) and, with
        ``same_filter``, ``torque_rmse_pct_of_range_same_filter`` and its ``_max``.
    """
    from gaitlib.kinetics.pipeline import run_ida

    stream = StreamingIDA.from_calibration(trial, window_s=window_s, **options)
    out = stream.replay(trial, realtime=realtime, n_frames=n_frames, progress=progress)
    if offline is None:
        offline = run_ida(trial, methods=("cfp",))
    acc = accuracy_against_offline(out, offline.torques["cfp"], offline.model)
    after = out["t_s"] >= trial.time_s[0] + window_s
    c = 1000.0 * out["compute_s"]
    stages = np.median(1000.0 * out["stage_s"], axis=0)
    rep = {"compute_ms_p50": float(np.percentile(c, 50)), "compute_ms_p99": float(np.percentile(c, 99)),
           "compute_ms_max": float(c.max()), "cpu_ms_p50": float(np.percentile(1000.0 * out["cpu_s"], 50)),
           "cpu_ms_p99": float(np.percentile(1000.0 * out["cpu_s"], 99)),
           "stage_ms_p50": dict(zip(STAGES, map(float, stages))),
           "gn_steps_mean": float(np.mean(out["gn_steps"])), "lag_ms": 1000.0 * stream.lag_s,
           "n_frames": int(len(c)), "torque_rmse_pct_of_range": acc,
           "torque_rmse_pct_of_range_max": max(acc.values())}
    if after.sum() > 1:  # frames the calibration (subject model, filter) has not seen
        held = accuracy_against_offline({k: v[after] for k, v in out.items()}, offline.torques["cfp"], offline.model)
        rep["torque_rmse_pct_of_range_after_window"] = held
        rep["torque_rmse_pct_of_range_after_window_max"] = max(held.values())
    if same_filter:
        ref = offline_local_fit_torques(offline, stream.weights, stream.lag_frames)
        same = accuracy_against_offline(out, ref, offline.model)
        rep["torque_rmse_pct_of_range_same_filter"] = same
        rep["torque_rmse_pct_of_range_same_filter_max"] = max(same.values())
    return rep


# ---------------------------------------------------------------------------------- CLI
def add_parser(sub) -> None:
    """Register ``gaitlib stream TRIAL.c3d`` on the ``gaitlib`` subparsers."""
    from pathlib import Path

    p = sub.add_parser("stream", help="replay a trial frame by frame through the streaming IDA")
    p.add_argument("trial", type=Path, help="C3D file with force plates under the feet (a belt per foot, or a plated walkway)")
    p.add_argument("--window", type=float, default=CALIBRATION_WINDOW_S,
                   help=f"calibration window at the start, s (default {CALIBRATION_WINDOW_S:g})")
    p.add_argument("--filter", choices=("calibrated", "local_fit"), default="calibrated",
                   help="filter of the coordinates: fitted to the offline smoothing of the calibration window "
                        "(default), or a local polynomial fit")
    p.add_argument("--lag", type=int, default=5, help="algorithmic lag in frames (default 5)")
    p.add_argument("--frames", type=int, help="replay only the first N frames")
    p.add_argument("--fast", action="store_true", help="do not wait for each frame's time (replay as fast as possible)")
    p.set_defaults(run=run)


def run(args) -> int:
    """Run ``gaitlib stream``: print latency percentiles and accuracy against the offline
    chain; exit 0, or 2 with a one-line message on bad input."""
    import sys

    from gaitlib.core.errors import C3DError
    from gaitlib.io.trial import load_trial

    try:
        trial = load_trial(args.trial)
        rep = stream_report(trial, window_s=args.window, realtime=not args.fast, n_frames=args.frames,
                            lag_frames=args.lag, filter=args.filter)
    except (C3DError, GaitlibError, FileNotFoundError, ValueError) as exc:
        print(f"gaitlib stream: {exc}", file=sys.stderr)
        return 2
    print(f"{args.trial}: {rep['n_frames']} frames streamed, lag {rep['lag_ms']:.0f} ms "
          f"({args.lag} frames at {trial.marker_rate_hz:g} Hz)")
    print(f"compute per frame: p50 {rep['compute_ms_p50']:.2f} ms, p99 {rep['compute_ms_p99']:.2f} ms, "
          f"max {rep['compute_ms_max']:.2f} ms (wall); CPU p50 {rep['cpu_ms_p50']:.2f} ms, "
          f"p99 {rep['cpu_ms_p99']:.2f} ms")
    print(f"filter: {args.filter}; joint-torque RMSE against the offline chain, % of each component's range "
          "(SSA + splines | the same chain with the stream's filter):")
    acc, same = rep["torque_rmse_pct_of_range"], rep["torque_rmse_pct_of_range_same_filter"]
    joints = list(dict.fromkeys(k.rsplit("_", 1)[0] for k in acc))
    for j in joints:
        print(f"  {j:10s} " + "  ".join(f"{ax} {acc[f'{j}_{ax}']:5.1f} | {same[f'{j}_{ax}']:4.1f}" for ax in "xyz"))
    after = rep.get("torque_rmse_pct_of_range_after_window_max")
    print(f"worst component: {rep['torque_rmse_pct_of_range_max']:.1f} % over all frames"
          + ("" if after is None else f", {after:.1f} % over the frames after the calibration window"))
    return 0
