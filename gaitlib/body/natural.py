"""Natural (mixed) coordinates for a planar open tree of rigid segments.

A second, independent route to inverse dynamics next to Pinocchio: the thesis's
formulation in dependent coordinates (Chapter 3, Sections 3.4–3.5), specialised to the
sagittal X–Z plane of the 2D model (Section 3.1.2, Table 3.5: 14 segments, 16 DOF).
Conventions (axes, units) are those of :mod:`gaitlib`.

Coordinates
    ``q = [x_0, z_0, x_1, z_1, …, φ_0, φ_1, …]``: the lab X–Z coordinates of every point
    (the root point first, then for each segment its distal point and its extra points),
    followed by one angle per segment. Adjacent segments *share* the point where they meet,
    which is how the revolute joints enter (no explicit joint equations).
Segment frame
    Origin at the segment's proximal point (proximal = towards the root of the tree, which
    need not be the anatomical sense: from a stance-ankle root the shank runs ankle→knee).
    Local ``x'`` points proximal→distal; local ``z' = x' × Y`` (so ``x' = X`` gives
    ``z' = Z``). Local positions are ``(along, perp)`` pairs in metres.
Angles
    The absolute angle ``θ`` of a segment is the rotation about lab +Y that takes lab +X
    onto ``x'``; ``x' = (cos θ, −sin θ)`` in (X, Z). A positive rotation about +Y turns +Z
    towards +X, as Pinocchio's ``JointModelRY``. The angle coordinate of the root segment is
    its absolute angle; every other angle is relative, ``φ_k = θ_k − θ_parent(k)``.
Drivers (Eq. (3.24)–(3.25))
    ``z = [x_root, z_root, φ_0, φ_1, …]`` (``g = n_segments + 2`` values): the root point
    and every angle are prescribed functions of time. This is the ordering of Pinocchio's
    ``q`` for a root ``PX·PZ·RY`` joint followed by one ``RY`` joint per segment.
Efforts (Section 3.5.5)
    With the equations of motion written ``M q̈ + Φ_qᵀ λ = Q`` (Eq. (3.54)), the force a
    driver exerts is ``−Φ_qᵀ λ`` restricted to its constraint, so the actuation is
    ``−λ_driver``. Joint torque ``τ_k`` is the moment about +Y (N·m) exerted *on segment k
    by its parent* (the reaction ``−τ_k`` acts on the parent); root force ``(F_x, F_z)`` (N)
    and moment ``M_y`` (N·m, about the root point) are exerted *by the ground on the root
    segment*. This equals Pinocchio's ``τ = rnea(q, v, a)`` for the equivalent model. (The
    thesis's Eq. (3.89) ``F_e = λ`` counts inertia forces in ``F_e``, hence the opposite sign.)

References
----------
García de Jalón, J. and Bayo, E. (1994). *Kinematic and Dynamic Simulation of Multibody
Systems: The Real-Time Challenge*. Springer.
Thesis, Chapter 3, Eqs. (3.1)–(3.7), (3.26)–(3.28), (3.33)–(3.64), (3.85)–(3.100);
Chapter 4, Eq. (4.6).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from gaitlib.core.errors import GaitlibError

__all__ = [
    "PlanarSegment",
    "PlanarTreeSpec",
    "NaturalModel",
    "DriverEfforts",
    "NaturalIDATrajectory",
    "ConvergenceError",
    "point_matrix_2d",
    "element_mass_matrix_2d",
    "element_mass_matrix_3d",
    "constraint_functions",
    "build_natural_model",
    "chain_configuration",
    "point_positions",
    "solve_position",
    "solve_velocity",
    "solve_acceleration",
    "velocity_transformation",
    "inverse_dynamics",
    "inverse_dynamics_trajectory",
]

Drivers = Callable[[float], tuple[ArrayLike, ArrayLike, ArrayLike]]
"""``drivers(t_s) -> (z, ż, z̈)``, each of shape ``(g,)`` in the driver order above."""

AngleConstraint = Literal["combined", "cross"]

_PERP = np.array([[0.0, -1.0], [1.0, 0.0]])  # (X, Z) of v × Y for v in the X–Z plane


class ConvergenceError(GaitlibError, RuntimeError):
    """The Newton–Raphson position solve did not reach its tolerance."""


# ----------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class PlanarSegment:
    """One rigid segment of a planar tree.

    Parameters
    ----------
    name : str
        Unique segment name.
    parent : int
        Index of the parent segment in :attr:`PlanarTreeSpec.segments`, ``-1`` for the root.
    proximal, distal : str
        Names of the two basic points. ``proximal`` is the joint shared with the parent (any
        point of the parent: its proximal, distal or an extra point); for the root it is the
        driven root point. ``distal`` is a new point.
    length_m : float
        Proximal–distal distance ``L`` (m), Eq. (3.26).
    mass_kg : float
        Segment mass (kg).
    com_local_m : tuple of float
        Centre of mass ``(along, perp)`` in the segment frame (m).
    inertia_com_kgm2 : float
        Moment of inertia about the axis through the COM parallel to Y (kg·m²).
    extra_points : tuple of (str, float, float)
        Further points ``(name, along, perp)`` fixed to the segment (m), e.g. the joints of a
        pelvis/HAT carrying several children; each is tied to the basic points by a linear
        constraint, the planar analogue of C07, Eq. (3.10).
    """

    name: str
    parent: int
    proximal: str
    distal: str
    length_m: float
    mass_kg: float
    com_local_m: tuple[float, float]
    inertia_com_kgm2: float
    extra_points: tuple[tuple[str, float, float], ...] = ()


@dataclass(frozen=True)
class PlanarTreeSpec:
    """A planar (sagittal X–Z) open tree of rigid segments.

    Segment 0 is the root (``parent == -1``); every other segment's parent has a smaller
    index. Validation happens on construction and raises :class:`ValueError` naming the
    segment or point at fault.
    """

    segments: tuple[PlanarSegment, ...]
    name: str = "planar_tree"

    def __post_init__(self) -> None:
        segs = self.segments
        if not segs:
            raise ValueError(f"{self.name}: the spec has no segments")
        names = [s.name for s in segs]
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: duplicated segment names in {names}")
        owner: dict[str, int] = {}  # point name -> segment index that owns it
        for k, s in enumerate(segs):
            where = f"{self.name}: segment {s.name!r}"
            if k == 0 and s.parent != -1:
                raise ValueError(f"{where} is first and must be the root (parent=-1)")
            if k > 0 and not 0 <= s.parent < k:
                raise ValueError(f"{where}: parent index {s.parent} must be in [0, {k - 1}]")
            if not (np.isfinite(s.length_m) and s.length_m > 0):
                raise ValueError(f"{where}: length_m={s.length_m} must be > 0")
            if not (np.isfinite(s.mass_kg) and s.mass_kg >= 0):
                raise ValueError(f"{where}: mass_kg={s.mass_kg} must be >= 0")
            if not (np.isfinite(s.inertia_com_kgm2) and s.inertia_com_kgm2 >= 0):
                raise ValueError(f"{where}: inertia_com_kgm2={s.inertia_com_kgm2} must be >= 0")
            if len(s.com_local_m) != 2:
                raise ValueError(f"{where}: com_local_m must be (along, perp)")
            if k == 0:
                owner[s.proximal] = 0
            else:
                p = segs[s.parent]
                parent_pts = {p.proximal, p.distal, *(e[0] for e in p.extra_points)}
                if s.proximal not in parent_pts:
                    raise ValueError(
                        f"{where}: proximal point {s.proximal!r} is not a point of its parent "
                        f"{p.name!r} (which has {sorted(parent_pts)})"
                    )
            for pt in (s.distal, *(e[0] for e in s.extra_points)):
                if pt in owner or pt == s.proximal:
                    raise ValueError(f"{where}: point {pt!r} is already defined")
                owner[pt] = k

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return len(self.segments)


# ------------------------------------------------------------------- element matrices
def point_matrix_2d(point_local_m: ArrayLike, length_m: float) -> NDArray[np.float64]:
    """Constant matrix ``C`` with ``r_P = C q_e`` for a point of a planar element.

    Planar version of Eq. (3.33)–(3.34): ``r_P = r_i + ā (r_j − r_i) + b̄ P (r_j − r_i)`` with
    ``ā = along/L``, ``b̄ = perp/L`` and ``P v = v × Y`` the in-plane perpendicular.

    Parameters
    ----------
    point_local_m : array_like, shape (2,)
        ``(along, perp)`` of P in the segment frame (m).
    length_m : float
        Element length ``L`` (m).

    Returns
    -------
    ndarray, shape (2, 4)
        Acting on ``q_e = [x_i, z_i, x_j, z_j]``.
    """
    a, b = np.asarray(point_local_m, dtype=float) / length_m
    eye = np.eye(2)
    return np.hstack([(1.0 - a) * eye - b * _PERP, a * eye + b * _PERP])


def element_mass_matrix_2d(
    mass_kg: float, com_local_m: ArrayLike, inertia_com_kgm2: float, length_m: float
) -> NDArray[np.float64]:
    """Constant mass matrix of a planar element defined by two points, Eq. (3.49).

    ``M_e = ∫ Cᵀ C dm`` with ``C`` from :func:`point_matrix_2d`; only the mass, the COM and
    the polar moment about the proximal point ``I_i = I_G + m |r'_G|²`` enter.

    Parameters
    ----------
    mass_kg : float
        Element mass (kg).
    com_local_m : array_like, shape (2,)
        COM ``(along, perp)`` in the segment frame (m).
    inertia_com_kgm2 : float
        Moment of inertia about Y through the COM (kg·m²).
    length_m : float
        Distance between the two basic points (m).

    Returns
    -------
    ndarray, shape (4, 4)
        Acting on ``q̇_e = [ẋ_i, ż_i, ẋ_j, ż_j]`` (kg); ``T = ½ q̇_eᵀ M_e q̇_e``, Eq. (3.39).

    Examples
    --------
    A uniform rod (m = 1 kg, L = 1 m) has ``I_i = 1/3``: the thesis's ``I_i / L²`` entry.

    >>> M = element_mass_matrix_2d(1.0, (0.5, 0.0), 1.0 / 12.0, 1.0)
    >>> M[[2, 0, 0], [2, 0, 2]].round(6).tolist()
    [0.333333, 0.333333, 0.166667]
    """
    m, L = float(mass_kg), float(length_m)
    xg, yg = np.asarray(com_local_m, dtype=float)
    i_i = float(inertia_com_kgm2) + m * (xg * xg + yg * yg)
    eye = np.eye(2)
    mii = (m - 2.0 * m * xg / L + i_i / L**2) * eye
    mij = (m * xg / L - i_i / L**2) * eye + (m * yg / L) * _PERP
    mjj = (i_i / L**2) * eye
    return np.block([[mii, mij], [mij.T, mjj]])


def element_mass_matrix_3d(
    mass_kg: float,
    com_local_m: ArrayLike,
    inertia_com_kgm2: ArrayLike,
    *,
    distal_local_m: ArrayLike,
    u_local: ArrayLike = (1.0, 0.0, 0.0),
    v_local: ArrayLike = (0.0, 1.0, 0.0),
) -> NDArray[np.float64]:
    """Constant mass matrix of a 3D element with two points and two unit vectors, Eq. (3.48).

    The element coordinates are ``q_e = [r_i, r_j, u, v]`` (12,). The local frame has its
    origin at point i; ``X' = [r'_j − r'_i, u', v']`` must be invertible (Eq. (3.36)).
    ``M_e = ∫ Aᵀ A dm`` (Eq. (3.39)) is built from ``m``, ``m d = m X'⁻¹ r'_G`` (Eq. (3.42)) and
    ``Z = X'⁻¹ J_i X'⁻ᵀ`` (Eq. (3.43)) with ``J_i = Π_G + m r'_G r'_Gᵀ`` (Eq. (3.47)) and
    ``Π_G = ½ tr(I_G) 𝟙 − I_G`` (Eq. (3.45)).

    Parameters
    ----------
    mass_kg : float
        Element mass (kg).
    com_local_m : array_like, shape (3,)
        COM in the local frame (m).
    inertia_com_kgm2 : array_like, shape (3, 3) or (3,)
        Inertia tensor about the COM in local axes (kg·m²); a 3-vector means principal moments.
    distal_local_m : array_like, shape (3,)
        Point j in the local frame (m).
    u_local, v_local : array_like, shape (3,)
        The two unit vectors in the local frame.

    Returns
    -------
    ndarray, shape (12, 12)
        ``T = ½ q̇_eᵀ M_e q̇_e``.

    Raises
    ------
    ValueError
        If ``r'_j − r'_i``, ``u'``, ``v'`` are coplanar, or ``u'``/``v'`` are not unit vectors.
    """
    m = float(mass_kg)
    rg = np.asarray(com_local_m, dtype=float).reshape(3)
    inertia = np.asarray(inertia_com_kgm2, dtype=float)
    inertia = np.diag(inertia) if inertia.shape == (3,) else inertia.reshape(3, 3)
    u, v = (np.asarray(w, dtype=float).reshape(3) for w in (u_local, v_local))
    for label, w in (("u_local", u), ("v_local", v)):
        if abs(np.linalg.norm(w) - 1.0) > 1e-12:
            raise ValueError(f"element_mass_matrix_3d: {label}={w} is not a unit vector")
    xp = np.column_stack([np.asarray(distal_local_m, dtype=float).reshape(3), u, v])
    if abs(np.linalg.det(xp)) < 1e-12 * max(1.0, np.abs(xp).max() ** 3):
        raise ValueError("element_mass_matrix_3d: r'_j - r'_i, u', v' are coplanar (X' singular)")
    xinv = np.linalg.inv(xp)
    d = xinv @ rg
    pi_g = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    z = xinv @ (pi_g + m * np.outer(rg, rg)) @ xinv.T
    moments = np.block([[np.array([[m]]), m * d[None, :]], [m * d[:, None], z]])  # ∫[1;a][1;a]ᵀ
    t = np.eye(4)
    t[0, 1] = -1.0  # [1, a1, a2, a3] -> [1 - a1, a1, a2, a3]
    return np.kron(t @ moments @ t.T, np.eye(3))


# -------------------------------------------------------------------------- topology
@dataclass(frozen=True)
class _Topology:
    point_names: tuple[str, ...]
    point_index: dict[str, int]
    prox: tuple[int, ...]
    dist: tuple[int, ...]
    extras: tuple[tuple[tuple[int, float, float], ...], ...]

    @classmethod
    def of(cls, spec: PlanarTreeSpec) -> _Topology:
        names = [spec.segments[0].proximal]
        for s in spec.segments:
            names += [s.distal, *(e[0] for e in s.extra_points)]
        index = {p: i for i, p in enumerate(names)}
        return cls(
            tuple(names),
            index,
            tuple(index[s.proximal] for s in spec.segments),
            tuple(index[s.distal] for s in spec.segments),
            tuple(tuple((index[e[0]], e[1], e[2]) for e in s.extra_points) for s in spec.segments),
        )


def constraint_functions(
    spec: PlanarTreeSpec, *, angle_constraint: AngleConstraint = "combined"
) -> dict[str, ca.Function]:
    """CasADi factory: constraints Φ(q, z) and their derivatives for a planar tree.

    Rows, scleronomic first (Eq. (3.1)): per segment one distance constraint Eq. (3.26), two
    rows per extra point (planar C07, Eq. (3.10)) and one angle relation; then the drivers
    ``x_root − z₀``, ``z_root − z₁``, ``φ_k − z_{k+2}`` (Eq. (3.24)–(3.25)). With ``a`` the
    parent's vector ``r_j − r_i`` (lab +X, length 1, for the root), ``b`` the segment's,
    ``s = (a × b)_Y = a_z b_x − a_x b_z`` and ``c = a·b``:

    * ``"cross"`` — Eq. (3.28): ``s − L_a L_b sin φ`` (singular at φ = ±90°);
    * ``"combined"`` — ``s cos φ − c sin φ = L_a L_b sin(θ_b − θ_a − φ)``, i.e.
      ``cos φ·(3.28) − sin φ·(3.27)``, regular for every φ (default; same multipliers of the
      drivers wherever both are regular).

    Parameters
    ----------
    spec : PlanarTreeSpec
        The tree.
    angle_constraint : {"combined", "cross"}
        Form of the angle relation.

    Returns
    -------
    dict of str to casadi.Function
        ``"phi"``: (q, z) → phi, Eq. (3.1); ``"phi_q"``: (q) → phi_q, Eq. (3.3);
        ``"phi_t"``: (q, zd) → phi_t, Eq. (3.6); ``"gamma"``: (q, qd, zd, zdd) → c with
        ``c = −Φ̇_q q̇ − Φ̇_t`` the acceleration right-hand side, Eq. (3.7)/(3.62).
        Shapes: q, qd (n,), z, zd, zdd (g,), phi (n,), phi_q (n, n).
    """
    if angle_constraint not in ("combined", "cross"):
        raise ValueError(f"angle_constraint={angle_constraint!r}: use 'combined' or 'cross'")
    topo = _Topology.of(spec)
    n_pts, n_seg = len(topo.point_names), spec.n_segments
    n, g = 2 * n_pts + n_seg, n_seg + 2
    q = ca.SX.sym("q", n)
    qd = ca.SX.sym("qd", n)
    z = ca.SX.sym("z", g)
    zd = ca.SX.sym("zd", g)
    zdd = ca.SX.sym("zdd", g)

    def pt(i: int) -> ca.SX:
        return q[2 * i : 2 * i + 2]

    def perp(w: ca.SX) -> ca.SX:
        return ca.vertcat(-w[1], w[0])

    rows: list[ca.SX] = []
    for k, s in enumerate(spec.segments):
        ri, rj = pt(topo.prox[k]), pt(topo.dist[k])
        b = rj - ri
        rows.append(ca.dot(b, b) - s.length_m**2)  # Eq. (3.26)
        for idx, along, across in topo.extras[k]:  # planar C07, Eq. (3.10)
            rows.append(pt(idx) - ri - (along / s.length_m) * b - (across / s.length_m) * perp(b))
        if s.parent < 0:
            a, la = ca.SX(ca.DM([1.0, 0.0])), 1.0
        else:
            a = pt(topo.dist[s.parent]) - pt(topo.prox[s.parent])
            la = spec.segments[s.parent].length_m
        phi_k = q[2 * n_pts + k]
        sin_ab = a[1] * b[0] - a[0] * b[1]
        if angle_constraint == "cross":  # Eq. (3.28)
            rows.append(sin_ab - la * s.length_m * ca.sin(phi_k))
        else:
            rows.append(sin_ab * ca.cos(phi_k) - ca.dot(a, b) * ca.sin(phi_k))
    root = topo.prox[0]
    rows += [q[2 * root] - z[0], q[2 * root + 1] - z[1]]  # Eq. (3.25)
    rows += [q[2 * n_pts + k] - z[2 + k] for k in range(n_seg)]  # Eq. (3.24)
    phi = ca.vertcat(*rows)
    assert phi.shape[0] == n, "square IDA system expected"

    phi_q = ca.jacobian(phi, q)
    phi_t = ca.jtimes(phi, z, zd)
    phi_dot = ca.jtimes(phi, q, qd) + phi_t
    gamma = -(ca.jtimes(phi_dot, q, qd) + ca.jtimes(phi_dot, z, zd) + ca.jtimes(phi, z, zdd))
    return {
        "phi": ca.Function("phi", [q, z], [phi], ["q", "z"], ["phi"]),
        "phi_q": ca.Function("phi_q", [q], [phi_q], ["q"], ["phi_q"]),
        "phi_t": ca.Function("phi_t", [q, zd], [phi_t], ["q", "zd"], ["phi_t"]),
        "gamma": ca.Function(
            "gamma", [q, qd, zd, zdd], [gamma], ["q", "qd", "zd", "zdd"], ["gamma"]
        ),
    }


class _FastEval:
    """Low-overhead numeric evaluation of a CasADi Function through ``Function.buffer``.

    The per-call cost of ``fn(...)`` from Python (~100 µs) dominates these small problems;
    the buffered dense copy costs a few µs. Outputs are returned as fresh arrays.
    """

    def __init__(self, fn: ca.Function) -> None:
        ins = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
        outs = [ca.densify(o) for o in fn.call(ins)]
        self._fn = ca.Function(f"{fn.name()}_dense", ins, outs)
        self._buf, self._trigger = self._fn.buffer()
        self._args = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
        self._flat = [np.zeros(fn.numel_out(i)) for i in range(fn.n_out())]
        self._res = [
            f.reshape((fn.size1_out(i), fn.size2_out(i)), order="F") for i, f in enumerate(self._flat)
        ]
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i, f in enumerate(self._flat):
            self._buf.set_res(i, memoryview(f))

    def __call__(self, *args: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        for dst, src in zip(self._args, args, strict=True):
            dst[:] = src
        self._trigger()
        return [r.copy() for r in self._res]


# ---------------------------------------------------------------------------- model
@dataclass(frozen=True)
class NaturalModel:
    """A planar tree in natural coordinates, ready for kinematic and inverse dynamic analysis.

    Build it with :func:`build_natural_model`. ``mass_matrix`` (n, n) and ``gravity_forces``
    (n,) are constant in natural coordinates (Eq. (3.49), Eq. (3.52)), so ``Q̄ = Q`` in
    Eq. (3.31) and no velocity-dependent inertia term exists.
    """

    spec: PlanarTreeSpec
    point_names: tuple[str, ...]
    n_q: int
    n_constraints_scleronomic: int
    driver_coordinates: tuple[int, ...]
    mass_matrix: NDArray[np.float64] = field(repr=False)
    gravity_forces: NDArray[np.float64] = field(repr=False)
    functions: dict[str, ca.Function] = field(repr=False)
    angle_constraint: AngleConstraint = "combined"
    _fast: dict[str, _FastEval] = field(repr=False, compare=False, default_factory=dict)

    def __post_init__(self) -> None:
        fns = self.functions
        q = ca.SX.sym("q", self.n_q)
        z = ca.SX.sym("z", self.n_dof)
        newton = ca.Function("newton", [q, z], [fns["phi"](q, z), fns["phi_q"](q)])
        self._fast.update({k: _FastEval(f) for k, f in fns.items()})
        self._fast["newton"] = _FastEval(newton)

    @property
    def n_dof(self) -> int:
        """Degrees of freedom ``g`` = number of drivers (root x, z and every angle)."""
        return len(self.driver_coordinates)

    def point_index(self, name: str) -> int:
        """Index of point ``name``; its coordinates are ``q[2i], q[2i+1]``."""
        try:
            return self.point_names.index(name)
        except ValueError:
            raise KeyError(f"{self.spec.name}: no point {name!r}; have {self.point_names}") from None


def build_natural_model(
    spec: PlanarTreeSpec,
    *,
    angle_constraint: AngleConstraint = "combined",
    gravity_mps2: float = 9.81,
) -> NaturalModel:
    """Assemble the global mass matrix, gravity forces and constraint functions.

    Parameters
    ----------
    spec : PlanarTreeSpec
        The tree.
    angle_constraint : {"combined", "cross"}
        See :func:`constraint_functions`.
    gravity_mps2 : float
        Magnitude of gravity along −Z (m/s²).

    Returns
    -------
    NaturalModel
        ``M`` assembled from the element matrices of Eq. (3.49) (Fig. 3.11); gravity
        ``Q = Σ Cᵀ(r'_G) (0, −m g)``, Eq. (3.52).
    """
    topo = _Topology.of(spec)
    n_pts = len(topo.point_names)
    n = 2 * n_pts + spec.n_segments
    mass = np.zeros((n, n))
    grav = np.zeros(n)
    for k, s in enumerate(spec.segments):
        dofs = [2 * topo.prox[k], 2 * topo.prox[k] + 1, 2 * topo.dist[k], 2 * topo.dist[k] + 1]
        mass[np.ix_(dofs, dofs)] += element_mass_matrix_2d(
            s.mass_kg, s.com_local_m, s.inertia_com_kgm2, s.length_m
        )
        grav[dofs] += point_matrix_2d(s.com_local_m, s.length_m).T @ np.array(
            [0.0, -s.mass_kg * gravity_mps2]
        )
    root = topo.prox[0]
    drivers = (2 * root, 2 * root + 1, *range(2 * n_pts, n))
    return NaturalModel(
        spec=spec,
        point_names=topo.point_names,
        n_q=n,
        n_constraints_scleronomic=n - len(drivers),
        driver_coordinates=drivers,
        mass_matrix=mass,
        gravity_forces=grav,
        functions=constraint_functions(spec, angle_constraint=angle_constraint),
        angle_constraint=angle_constraint,
    )


def _vec(x: ArrayLike, size: int, label: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=float)
    if arr.shape != (size,):
        raise ValueError(f"{label}: expected shape ({size},), got {arr.shape}")
    return arr


def chain_configuration(model: NaturalModel, z: ArrayLike) -> NDArray[np.float64]:
    """Coordinates ``q`` (n,) placed by walking the tree from the driver values ``z`` (g,).

    Explicit forward kinematics (absolute angle = sum of relative angles along the path); used
    as the default starting point of :func:`solve_position`.
    """
    spec = model.spec
    z = _vec(z, model.n_dof, "z")
    n_pts = len(model.point_names)
    q = np.zeros(model.n_q)
    theta = np.zeros(spec.n_segments)
    root = model.point_index(spec.segments[0].proximal)
    q[2 * root : 2 * root + 2] = z[:2]
    for k, s in enumerate(spec.segments):
        theta[k] = z[2 + k] + (theta[s.parent] if s.parent >= 0 else 0.0)
        ri = q[2 * model.point_index(s.proximal) :][:2].copy()
        ex = np.array([np.cos(theta[k]), -np.sin(theta[k])])
        for name, along, across in ((s.distal, s.length_m, 0.0), *s.extra_points):
            j = model.point_index(name)
            q[2 * j : 2 * j + 2] = ri + along * ex + across * (_PERP @ ex)
    q[2 * n_pts :] = z[2:]
    return q


def point_positions(model: NaturalModel, q: ArrayLike) -> NDArray[np.float64]:
    """Point coordinates, shape (n_points, 2) as (X, Z) in m, ordered as ``model.point_names``."""
    q = _vec(q, model.n_q, "q")
    return q[: 2 * len(model.point_names)].reshape(-1, 2).copy()


# ------------------------------------------------------------------------ kinematics
def _lsq_solve(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a x = b`` by LU when ``a`` is square and regular, else in the least-squares sense."""
    if a.shape[0] == a.shape[1]:
        try:
            x = np.linalg.solve(a, b)
            if np.all(np.isfinite(x)):
                return x
        except np.linalg.LinAlgError:
            pass
    return np.linalg.lstsq(a, b, rcond=None)[0]


def solve_position(
    model: NaturalModel,
    z: ArrayLike,
    *,
    q0: ArrayLike | None = None,
    tol: float = 1e-9,
    max_iter: int = 50,
) -> tuple[NDArray[np.float64], int]:
    """Least-squares Newton–Raphson position solve, Eq. (3.2)–(3.5).

    Iterates ``Φ_qᵀΦ_q Δq = −Φ_qᵀ Φ`` (falling back to an SVD least-squares step if that
    matrix is singular) until ``‖Δq‖ < tol``.

    Parameters
    ----------
    model : NaturalModel
        The model.
    z : array_like, shape (g,)
        Driver values at this instant (m, rad).
    q0 : array_like, shape (n,), optional
        Starting guess (e.g. the previous frame); default :func:`chain_configuration`.
    tol : float
        Tolerance on ``‖Δq‖`` (thesis: 1e-9).
    max_iter : int
        Iteration cap.

    Returns
    -------
    q : ndarray, shape (n,)
        Coordinates satisfying ``Φ(q, t) = 0``.
    iterations : int
        Newton–Raphson iterations used.

    Raises
    ------
    ConvergenceError
        If ``‖Δq‖`` is still above ``tol`` after ``max_iter`` iterations.
    """
    z = _vec(z, model.n_dof, "z")
    q = chain_configuration(model, z) if q0 is None else _vec(q0, model.n_q, "q0").copy()
    newton = model._fast["newton"]
    step = np.inf
    for it in range(1, max_iter + 1):
        phi, jac = newton(q, z)
        phi = phi.ravel()
        dq = _lsq_solve(jac.T @ jac, -(jac.T @ phi))  # Eq. (3.5)
        q += dq
        step = float(np.linalg.norm(dq))
        if step < tol:
            return q, it
    raise ConvergenceError(
        f"{model.spec.name}: position solve did not converge in {max_iter} iterations "
        f"(last |dq| = {step:.3e} > tol = {tol:.1e})"
    )


def solve_velocity(model: NaturalModel, q: ArrayLike, zd: ArrayLike) -> NDArray[np.float64]:
    """Velocities from ``Φ_q q̇ = −Φ_t``, Eq. (3.6).

    Φ_q is square in an IDA and solved by LU; if it is singular the least-squares solution
    (as Eq. (3.5)) is returned.

    Parameters
    ----------
    model : NaturalModel
        The model.
    q : array_like, shape (n,)
        Coordinates satisfying the constraints.
    zd : array_like, shape (g,)
        Driver velocities (m/s, rad/s).

    Returns
    -------
    ndarray, shape (n,)
        ``q̇``.
    """
    q = _vec(q, model.n_q, "q")
    zd = _vec(zd, model.n_dof, "zd")
    rhs = -model._fast["phi_t"](q, zd)[0].ravel()
    return _lsq_solve(model._fast["phi_q"](q)[0], rhs)


def solve_acceleration(
    model: NaturalModel, q: ArrayLike, qd: ArrayLike, zd: ArrayLike, zdd: ArrayLike
) -> NDArray[np.float64]:
    """Accelerations from ``Φ_q q̈ = −Φ̇_q q̇ − Φ̇_t ≡ c``, Eq. (3.7)/(3.62), solved as
    :func:`solve_velocity`.

    Parameters
    ----------
    model : NaturalModel
        The model.
    q, qd : array_like, shape (n,)
        Consistent coordinates and velocities.
    zd, zdd : array_like, shape (g,)
        Driver velocities and accelerations (m/s, rad/s; m/s², rad/s²).

    Returns
    -------
    ndarray, shape (n,)
        ``q̈``.
    """
    q, qd = _vec(q, model.n_q, "q"), _vec(qd, model.n_q, "qd")
    zd, zdd = _vec(zd, model.n_dof, "zd"), _vec(zdd, model.n_dof, "zdd")
    c = model._fast["gamma"](q, qd, zd, zdd)[0].ravel()
    return _lsq_solve(model._fast["phi_q"](q)[0], c)


def velocity_transformation(
    model: NaturalModel, q: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Matrices R and S of the velocity transformation, Eq. (3.56)–(3.61).

    The independent coordinates are the driven ones (root point, angles): ``ż = B q̇``.
    ``[Φ_q^s; B]⁻¹ = [S  R]`` with ``Φ_q^s`` the scleronomic rows, so that
    ``q̇ = S b + R ż`` (Eq. (3.58)) and ``q̈ = S c + R z̈`` (Eq. (3.64)).

    Parameters
    ----------
    model : NaturalModel
        The model.
    q : array_like, shape (n,)
        Coordinates satisfying the constraints.

    Returns
    -------
    R : ndarray, shape (n, g)
        Columns span the admissible velocities.
    S : ndarray, shape (n, n - g)
        Particular-solution matrix for the scleronomic right-hand side.
    """
    q = _vec(q, model.n_q, "q")
    ms = model.n_constraints_scleronomic
    jac = model._fast["phi_q"](q)[0]
    # The driver rows of Φ_q are exactly B (Eq. (3.57)); Φ_q is [Φ_q^s; B].
    inv = np.linalg.inv(jac)
    return inv[:, ms:], inv[:, :ms]


# --------------------------------------------------------------------------- dynamics
@dataclass(frozen=True)
class DriverEfforts:
    """Actuation found by inverse dynamics at one instant (sign convention: module docstring).

    Attributes
    ----------
    root_force_N : ndarray, shape (2,)
        ``(F_x, F_z)`` exerted on the root segment at the root point (N).
    root_moment_Nm : float
        ``M_y`` exerted on the root segment about the root point (N·m).
    joint_torque_Nm : ndarray, shape (n_segments - 1,)
        ``τ_k`` about +Y on segment k+1 by its parent (N·m), segment order.
    generalized : ndarray, shape (g,)
        ``[F_x, F_z, M_y, τ_1, …]``, the order of Pinocchio's ``τ`` for the equivalent model.
    multipliers : ndarray, shape (n,)
        All Lagrange multipliers λ of Eq. (3.54).
    """

    root_force_N: NDArray[np.float64]
    root_moment_Nm: float
    joint_torque_Nm: NDArray[np.float64]
    generalized: NDArray[np.float64]
    multipliers: NDArray[np.float64]


def inverse_dynamics(
    model: NaturalModel,
    q: ArrayLike,
    qdd: ArrayLike,
    *,
    method: Literal["multipliers", "matrix_r"] = "multipliers",
) -> DriverEfforts:
    """Inverse dynamics in natural coordinates, Eq. (3.54) or Eq. (4.6).

    ``"multipliers"`` solves ``Φ_qᵀ λ = Q − M q̈`` (Φ_q is square in an IDA) and returns the
    actuation ``−λ`` of the driver rows (Section 3.5.5). ``"matrix_r"`` projects instead:
    ``Q_m = Rᵀ (M q̈ − Q)`` (Eq. (4.6) with ``q̈ = R z̈ + S c``), which gives the same numbers and
    no multipliers of the scleronomic rows (``multipliers`` then holds NaN there). The
    velocities do not enter: M and Q are constant (Eq. (3.31), ``Q̄ = Q``).

    Parameters
    ----------
    model : NaturalModel
        The model.
    q : array_like, shape (n,)
        Coordinates satisfying the constraints.
    qdd : array_like, shape (n,)
        Accelerations satisfying Eq. (3.7).
    method : {"multipliers", "matrix_r"}
        Which of the two equivalent routes.

    Returns
    -------
    DriverEfforts
        Root force/moment and joint torques.
    """
    q, qdd = _vec(q, model.n_q, "q"), _vec(qdd, model.n_q, "qdd")
    resid = model.gravity_forces - model.mass_matrix @ qdd
    ms = model.n_constraints_scleronomic
    if method == "multipliers":
        lam = np.linalg.solve(model._fast["phi_q"](q)[0].T, resid)
        effort = -lam[ms:]
    elif method == "matrix_r":
        r, _ = velocity_transformation(model, q)
        effort = -(r.T @ resid)
        lam = np.concatenate([np.full(ms, np.nan), -effort])
    else:
        raise ValueError(f"method={method!r}: use 'multipliers' or 'matrix_r'")
    return DriverEfforts(
        root_force_N=effort[:2].copy(),
        root_moment_Nm=float(effort[2]),
        joint_torque_Nm=effort[3:].copy(),
        generalized=effort,
        multipliers=lam,
    )


@dataclass(frozen=True)
class NaturalIDATrajectory:
    """Kinematics and actuation over a time series; arrays are ``(n_frames, …)``."""

    t_s: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    generalized: NDArray[np.float64]
    iterations: NDArray[np.int64]
    joint_names: tuple[str, ...]

    @property
    def root_force_N(self) -> NDArray[np.float64]:
        """``(F_x, F_z)`` on the root segment, shape (n_frames, 2) (N)."""
        return self.generalized[:, :2]

    @property
    def root_moment_Nm(self) -> NDArray[np.float64]:
        """``M_y`` on the root segment about the root point, shape (n_frames,) (N·m)."""
        return self.generalized[:, 2]

    @property
    def joint_torque_Nm(self) -> NDArray[np.float64]:
        """Joint torques, shape (n_frames, n_segments − 1), columns ``joint_names`` (N·m)."""
        return self.generalized[:, 3:]


def inverse_dynamics_trajectory(
    model: NaturalModel,
    drivers: Drivers,
    t_s: Sequence[float] | NDArray[np.float64],
    *,
    tol: float = 1e-9,
) -> NaturalIDATrajectory:
    """Position, velocity, acceleration and inverse dynamic analysis for every instant.

    Each frame starts the Newton–Raphson solve from the previous frame's solution.

    Parameters
    ----------
    model : NaturalModel
        The model.
    drivers : callable
        ``drivers(t_s) -> (z, ż, z̈)``, each (g,), e.g. B-spline fits of measured data.
    t_s : array_like, shape (n_frames,)
        Instants (s).
    tol : float
        Position tolerance on ``‖Δq‖``.

    Returns
    -------
    NaturalIDATrajectory
        ``joint_names`` are the names of the segments the torques act on.
    """
    t = np.asarray(t_s, dtype=float).ravel()
    n, g = model.n_q, model.n_dof
    q_all, qd_all, qdd_all = (np.empty((t.size, n)) for _ in range(3))
    eff = np.empty((t.size, g))
    its = np.empty(t.size, dtype=np.int64)
    q_prev: NDArray[np.float64] | None = None
    for f, tf in enumerate(t):
        z, zd, zdd = (_vec(v, g, f"drivers({tf:g})") for v in drivers(float(tf)))
        q, its[f] = solve_position(model, z, q0=q_prev, tol=tol)
        qd = solve_velocity(model, q, zd)
        qdd = solve_acceleration(model, q, qd, zd, zdd)
        eff[f] = inverse_dynamics(model, q, qdd).generalized
        q_all[f], qd_all[f], qdd_all[f] = q, qd, qdd
        q_prev = q
    return NaturalIDATrajectory(
        t_s=t,
        q=q_all,
        qd=qd_all,
        qdd=qdd_all,
        generalized=eff,
        iterations=its,
        joint_names=tuple(s.name for s in model.spec.segments[1:]),
    )
