"""Kinematics: joint centres and segment axes from marker trajectories.

This part evaluates the marker-set rules of :mod:`gaitlib.protocols.markersets` (thesis Table A.1,
or our HBM2 set) for every frame at once: one generic evaluator walks each rule's syntax
tree with NumPy arrays ``(n_frames, 3)``. Conventions are those of :mod:`gaitlib` (lab X
forward, Y left, Z up; metres). Consistency, angles and further functions are added to this
module later.

Main entry points
-----------------
:func:`joint_centres`
    Marker set + markers (+ subject parameters) → :class:`JointCentres`.
:func:`evaluate_rules`
    Raw evaluator: rules → ``dict`` of arrays.
:func:`segment_lengths`
    Distances between the joints of each segment over time — the raw inconsistency of
    marker-based kinematics (analogue of thesis Fig. 4.6).

References
----------
Vaughan, C. L., Davis, B. L. & O'Connor, J. C. (1992). *Dynamics of Human Gait*. Human
Kinetics.
Harrington, M. E. et al. (2007). *J. Biomech.* 40, 595–602.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from itertools import combinations
from typing import Union

import numpy as np
from numpy.typing import ArrayLike

from gaitlib.core.errors import GaitlibError
from gaitlib.protocols.markersets import (
    BUILTIN_PARAMS,
    MarkerSet,
    RuleError,
    Segment,
    load_markerset,
    parse_rule,
    rule_symbols,
)

__all__ = [
    "DegenerateGeometryError",
    "JointCentres",
    "KinematicsError",
    "MissingMarkersError",
    "MissingParametersError",
    "RuleError",
    "evaluate_rules",
    "joint_centres",
    "nearest_rotation",
    "segment_lengths",
]

#: Below this length (m) a vector cannot be normalised.
_TINY = 1e-12

_Value = Union[float, np.ndarray]  # float constant, (n, 1) scalar series or (n, 3) vector


class KinematicsError(GaitlibError, ValueError):
    """Base class of the errors raised while computing kinematics from markers."""


class MissingMarkersError(KinematicsError):
    """Markers needed by the rules are absent; ``missing`` lists all of them (ids)."""

    def __init__(self, markerset: str, missing: Iterable[str], labels: Mapping[str, str]) -> None:
        self.missing = tuple(missing)
        shown = ", ".join(m if labels.get(m, m) == m else f"{m} ({labels[m]})" for m in self.missing)
        super().__init__(f"marker set {markerset!r}: {len(self.missing)} marker(s) missing: {shown}")


class MissingParametersError(KinematicsError):
    """Subject parameters needed by the rules have no value; ``missing`` lists them."""

    def __init__(self, markerset: str, missing: Iterable[str]) -> None:
        self.missing = tuple(missing)
        super().__init__(f"marker set {markerset!r}: parameter(s) without value: {', '.join(self.missing)}")


class DegenerateGeometryError(KinematicsError):
    """A rule normalises a (near) zero vector, e.g. coincident markers; names rule and frames."""


# ---------------------------------------------------------------------------- evaluator
def _is_vec(x: _Value) -> bool:
    return isinstance(x, np.ndarray) and x.shape[-1] == 3


def _kind(x: _Value) -> str:
    return "vector" if _is_vec(x) else "scalar"


class _Evaluator:
    def __init__(self, exprs: Mapping[str, str], trees: Mapping[str, ast.Expression],
                 leaves: Mapping[str, _Value], n_frames: int) -> None:
        self.exprs, self.trees, self.n = exprs, trees, n_frames
        self.values: dict[str, _Value] = dict(leaves)
        self.active: list[str] = []

    def get(self, name: str) -> _Value:
        if name in self.values:
            return self.values[name]
        if name in self.active:  # only reachable for unvalidated plain mappings
            cycle = self.active[self.active.index(name):] + [name]
            raise RuleError(name, f"dependency cycle {' -> '.join(cycle)}")
        self.active.append(name)
        rule = name
        value = self.node(self.trees[rule].body, rule)
        self.active.pop()
        self.values[name] = value
        return value

    def fail(self, rule: str, msg: str) -> RuleError:
        return RuleError(rule, f"{msg} in {self.exprs[rule]!r}")

    def node(self, node: ast.AST, rule: str) -> _Value:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return self.get(node.id)
        if isinstance(node, ast.UnaryOp):
            x = self.node(node.operand, rule)
            return -x if isinstance(node.op, ast.USub) else x
        if isinstance(node, ast.BinOp):
            a, b = self.node(node.left, rule), self.node(node.right, rule)
            if isinstance(node.op, (ast.Add, ast.Sub)):
                if _is_vec(a) != _is_vec(b):
                    raise self.fail(rule, f"cannot add/subtract a {_kind(a)} and a {_kind(b)}")
                return a + b if isinstance(node.op, ast.Add) else a - b
            if isinstance(node.op, ast.Mult):
                if _is_vec(a) and _is_vec(b):
                    raise self.fail(rule, "vector * vector is undefined (use dot() or cross())")
                return a * b
            if _is_vec(b):
                raise self.fail(rule, "cannot divide by a vector")
            with np.errstate(divide="ignore", invalid="ignore"):
                return a / b
        if isinstance(node, ast.Call):
            return self.call(node.func.id, [self.node(x, rule) for x in node.args], rule)  # type: ignore[attr-defined]
        raise self.fail(rule, f"unsupported node {type(node).__name__}")  # pragma: no cover

    def call(self, f: str, args: list[_Value], rule: str) -> _Value:
        vec_fns = {"unit", "norm", "cross", "dot", "dist", "mid"}
        want_vec = f in vec_fns
        for a in args:
            if _is_vec(a) != want_vec:
                raise self.fail(rule, f"{f}() needs {'vector' if want_vec else 'scalar'} arguments, got a {_kind(a)}")
        if f == "unit":
            (a,) = args
            n = np.linalg.norm(a, axis=-1, keepdims=True)
            bad = np.flatnonzero(np.isfinite(n[:, 0]) & (n[:, 0] < _TINY))
            if bad.size:
                raise DegenerateGeometryError(
                    f"rule {rule!r}: unit() of a zero-length vector at frame(s) {bad[:10].tolist()}"
                    f"{' ...' if bad.size > 10 else ''} in {self.exprs[rule]!r} (coincident markers?)")
            return a / n
        if f == "cross":
            return np.cross(args[0], args[1])
        if f == "dot":
            return np.sum(args[0] * args[1], axis=-1, keepdims=True)
        if f == "norm":
            return np.linalg.norm(args[0], axis=-1, keepdims=True)
        if f == "dist":
            return np.linalg.norm(args[0] - args[1], axis=-1, keepdims=True)
        if f == "mid":
            return sum(args[1:], args[0]) / len(args)
        with np.errstate(invalid="ignore"):
            return {"sqrt": np.sqrt, "cos": np.cos, "sin": np.sin}[f](args[0])


def _as_trajectory(name: str, value: ArrayLike) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise KinematicsError(f"marker {name!r}: expected shape (n_frames, 3), got {arr.shape}")
    return arr


def evaluate_rules(
    rules: MarkerSet | Mapping[str, str],
    markers: Mapping[str, ArrayLike],
    *,
    params: Mapping[str, float] | None = None,
    outputs: Iterable[str] | None = None,
) -> dict[str, np.ndarray]:
    """Evaluate joint/axis rules for all frames at once.

    Parameters
    ----------
    rules : MarkerSet or Mapping[str, str]
        A marker set (its ``rules``: joints, axes ``u_SEG``…, aux), or a plain mapping
        ``symbol -> expression`` in the rule language of :mod:`gaitlib.protocols.markersets`.
    markers : Mapping[str, array_like]
        Marker trajectories, each ``(n_frames, 3)`` in metres, lab frame. With a
        :class:`MarkerSet`, keys may be marker ids (``"M3"``) or C3D labels;
        extra keys are ignored. NaN (gaps) propagate to the results.
    params : Mapping[str, float], optional
        Subject parameters (e.g. Table 3.2 ``A2``, m); override the set's defaults.
    outputs : iterable of str, optional
        Rule symbols to compute (default: all rules). Only their dependencies are needed.

    Returns
    -------
    dict[str, numpy.ndarray]
        ``symbol -> (n_frames, 3)`` for points and vectors, ``(n_frames,)`` for scalars.

    Raises
    ------
    MissingMarkersError
        Needed markers absent (lists all of them).
    MissingParametersError
        Needed parameters without value (lists all of them).
    RuleError
        Invalid rule, undefined symbol, cycle or type mismatch (names the rule).
    DegenerateGeometryError
        A normalisation of a zero-length vector (names the rule and frames).

    Examples
    --------
    >>> import numpy as np
    >>> out = evaluate_rules({"K": "mid(A, B)", "e": "unit(B - A)"},
    ...                      {"A": np.zeros((1, 3)), "B": np.array([[0.0, 0.2, 0.0]])})
    >>> out["K"], out["e"]
    (array([[0. , 0.1, 0. ]]), array([[0., 1., 0.]]))
    """
    params = dict(params or {})
    if isinstance(rules, MarkerSet):
        ms = rules
        exprs, trees = ms.rules, ms.trees
        wanted = list(exprs) if outputs is None else list(outputs)
        for w in wanted:
            if w not in exprs:
                raise RuleError(w, f"no such rule in marker set {ms.name!r}")
        deps = ms.dependencies(wanted)
        by_id: dict[str, ArrayLike] = {}
        for key, val in markers.items():
            try:
                by_id[ms.marker_id(key)] = val
            except KeyError:
                continue
        need_m = [m for m in ms.markers if m in deps]
        missing = [m for m in need_m if m not in by_id]
        if missing:
            raise MissingMarkersError(ms.name, missing, {m.id: m.label for m in ms.markers.values()})
        pvals = {**ms.defaults(), **params}
        missing_p = [p for p in (*ms.params, *BUILTIN_PARAMS) if p in deps and p not in pvals]
        if missing_p:
            raise MissingParametersError(ms.name, missing_p)
        leaves_m = {m: _as_trajectory(m, by_id[m]) for m in need_m}
        set_name = ms.name
    else:
        exprs = dict(rules)
        trees = {r: parse_rule(r, e) for r, e in exprs.items()}
        known = set(exprs) | set(params) | set(markers)
        for r, t in trees.items():
            unknown = sorted(rule_symbols(t) - known)
            if unknown:
                raise RuleError(r, f"undefined symbol(s) {', '.join(unknown)} in {exprs[r]!r} "
                                   "(not a rule, parameter or marker)")
        wanted = list(exprs) if outputs is None else list(outputs)
        for w in wanted:
            if w not in exprs:
                raise RuleError(w, "no such rule")
        pvals = params
        leaves_m = {m: _as_trajectory(m, v) for m, v in markers.items() if m not in exprs}
        set_name = "<rules>"
    sizes = {a.shape[0] for a in leaves_m.values()}
    if len(sizes) > 1:
        raise KinematicsError(f"marker set {set_name!r}: markers have different frame counts {sorted(sizes)}")
    n = sizes.pop() if sizes else 1
    leaves: dict[str, _Value] = {**{p: float(v) for p, v in pvals.items()}, **leaves_m}
    ev = _Evaluator(exprs, trees, leaves, n)
    out: dict[str, np.ndarray] = {}
    for w in wanted:
        v = ev.get(w)
        if isinstance(v, float):
            v = np.full(n, v)
        elif not _is_vec(v):
            v = v[:, 0]
        out[w] = v
    return out


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class JointCentres:
    """Joint centres and segment axes of one trial, computed from markers.

    Attributes
    ----------
    markerset : MarkerSet
        The rules used.
    values : Mapping[str, numpy.ndarray]
        Every evaluated rule symbol (joints ``(n_frames, 3)``, axes ``(n_frames, 3)``,
        scalars ``(n_frames,)``).
    """

    markerset: MarkerSet
    values: Mapping[str, np.ndarray]

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(next(iter(self.values.values())).shape[0])

    @property
    def joints(self) -> dict[str, np.ndarray]:
        """All joint centres ``id -> (n_frames, 3)`` (m)."""
        return {j: self.values[j] for j in self.markerset.joints}

    def joint(self, name: str) -> np.ndarray:
        """Joint centre ``(n_frames, 3)`` in metres, by id (``"J2"``) or label (``"RHJC"``)."""
        return self.values[self.markerset.joint_id(name)]

    def origin(self, segment: str) -> np.ndarray:
        """Origin of ``segment``: its proximal joint (thesis Sec. 3.2), ``(n_frames, 3)``."""
        return self.joint(self._segment(segment).proximal)

    def _segment(self, segment: str) -> Segment:
        try:
            return self.markerset.segments[segment]
        except KeyError:
            raise KeyError(f"marker set {self.markerset.name!r} has no segment {segment!r}") from None

    def axes(self, segment: str, *, orthonormalise: bool = True) -> np.ndarray:
        """Rotation matrices of ``segment`` with columns ``u, v, w``.

        Parameters
        ----------
        segment : str
            Segment id (Table 3.1 acronym, e.g. ``"RS"``).
        orthonormalise : bool, keyword-only
            Replace each stacked ``[u v w]`` by the nearest rotation matrix in the
            Frobenius norm (polar decomposition from the SVD ``M = U S Vᵀ``, ``R = U Vᵀ``).
            The shipped rules already give orthonormal triads (two vectors from markers,
            the third as a cross product), so this only removes rounding; it guards
            hand-written rules. ``False`` returns the raw stack.

        Returns
        -------
        numpy.ndarray
            ``(n_frames, 3, 3)``; ``R[k] @ x_local + origin[k]`` maps segment to lab
            coordinates. Frames with NaN stay NaN.

        Raises
        ------
        RuleError
            If a finite frame is left-handed or singular (``det [u v w] <= 0``).
        """
        seg = self._segment(segment)
        m = np.stack([self.values[s] for s in seg.axis_symbols], axis=-1)
        if not orthonormalise:
            return m
        ok = np.isfinite(m).all(axis=(1, 2))
        det = np.linalg.det(m[ok])
        if np.any(det <= 1e-9):
            raise RuleError(seg.axis_symbols[0], f"axes of segment {segment!r} are not a right-handed "
                                                 f"triad (min det {det.min():.3g})")
        out = np.full_like(m, np.nan)
        out[ok] = nearest_rotation(m[ok])
        return out

    def segment_lengths(self) -> dict[str, np.ndarray]:
        """Inter-joint distances per segment over time; see :func:`segment_lengths`."""
        return segment_lengths(self)


#: Below this departure from orthonormality, max |MᵀM − I|, :func:`nearest_rotation` takes
#: Newton steps instead of an SVD.
_NEARLY_ORTHONORMAL = 1e-6


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation nearest to each matrix in the Frobenius norm (orthogonal polar factor),
    shape (n, 3, 3) → (n, 3, 3).

    From the SVD ``M = U S Vᵀ``: ``R = U Vᵀ``. When every matrix is already orthonormal to
    within :data:`_NEARLY_ORTHONORMAL` (the shipped rules' triads, to rounding), the same
    factor by Newton's polar iteration ``R ← ½ (R + R⁻ᵀ)``, which converges quadratically
    (three steps reach rounding from 1e-6), with ``R⁻ᵀ`` from the cross products of the
    columns (cofactors / determinant) — for all frames at once, without a batched SVD.
    """
    m = np.asarray(m, dtype=float)
    if not len(m):
        return m.copy()
    gram = np.swapaxes(m, -1, -2) @ m
    if np.abs(gram - np.eye(3)).max() >= _NEARLY_ORTHONORMAL:
        u, _, vt = np.linalg.svd(m)
        return u @ vt
    r = m
    for _ in range(3):
        cof = np.empty_like(r)  # det · R⁻ᵀ: columns b × c, c × a, a × b of R = [a b c]
        for col, (i, j) in enumerate(((1, 2), (2, 0), (0, 1))):
            x, y = r[:, :, i], r[:, :, j]
            cof[:, 0, col] = x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1]
            cof[:, 1, col] = x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2]
            cof[:, 2, col] = x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]
        det = np.sum(r[:, :, 0] * cof[:, :, 0], axis=1)
        r = 0.5 * (r + cof / det[:, None, None])
    return r


def joint_centres(
    markerset: MarkerSet | str,
    markers: Mapping[str, ArrayLike],
    *,
    params: Mapping[str, float] | None = None,
) -> JointCentres:
    """Joint centres and segment axes from marker trajectories.

    Parameters
    ----------
    markerset : MarkerSet or str
        Marker set or shipped name (``"thesis37"``: Table A.1; ``"hbm2"``).
    markers : Mapping[str, array_like]
        ``(n_frames, 3)`` trajectories in metres (lab frame), keyed by id or label.
    params : Mapping[str, float], optional
        Subject parameters (thesis: Table 3.2 ``A2``, ``A11``…``A18`` in m).

    Returns
    -------
    JointCentres

    Examples
    --------
    >>> ms = load_markerset("thesis37")
    >>> sorted(ms.dependencies(["J13"]) & set(ms.markers))
    ['M1', 'M2', 'M3']
    """
    ms = load_markerset(markerset) if isinstance(markerset, str) else markerset
    return JointCentres(ms, evaluate_rules(ms, markers, params=params))


def segment_lengths(centres: JointCentres) -> dict[str, np.ndarray]:
    """Distances between the joints of each segment, frame by frame.

    For a rigid model these are constant; from markers they are not (skin motion, rule
    errors) — the raw inconsistency, analogue of thesis Fig. 4.6.

    Parameters
    ----------
    centres : JointCentres

    Returns
    -------
    dict[str, numpy.ndarray]
        ``(n_frames,)`` in metres. Key ``"RS"`` for a segment with one distal joint
        (proximal → distal); ``"P:J1-J2"`` etc. for every joint pair of a segment with
        several distal joints (pelvis, torso; cf. thesis Fig. 3.7). Segments without a
        distal joint (head, hands, forefeet) have no entry.
    """
    out: dict[str, np.ndarray] = {}
    for seg in centres.markerset.segments.values():
        joints = (seg.proximal, *seg.distal)
        if len(joints) == 2:
            a, b = joints
            out[seg.id] = np.linalg.norm(centres.joint(b) - centres.joint(a), axis=-1)
        else:
            for a, b in combinations(joints, 2):
                out[f"{seg.id}:{a}-{b}"] = np.linalg.norm(centres.joint(b) - centres.joint(a), axis=-1)
    return out

