"""Body segment parameters (BSP): the thesis tables and the published regressions.

Conventions are those of :mod:`gaitlib` (lab X forward, Y left, Z up; SI units; side suffixes
``_r`` / ``_l``).  Every segment frame has its origin at the segment's *proximal joint* (the
joint nearer the pelvis in the kinematic tree) and its axes aligned with the lab axes in the
reference posture (thesis Section 3.2, Fig. 3.5(d)); centres of mass are expressed in that
frame and the principal moments of inertia are about the COM along those axes (thesis
Section 3.3).

Data sets (typed TOML tables in ``gaitlib/tables``, each with its citation)

* :func:`thesis_subject` — thesis Table 3.2 (measurements A1…A20) plus height 1.82 m.
* :func:`thesis_table_3_4` / :func:`thesis_table_3_5` — the thesis BSP tables as printed.
  The printed masses of Table 3.4 sum to 74.0 kg, not to the subject's 85 kg.
* :func:`bsp_thesis_3d` — our re-derivation for the 18-segment model: Vaughan et al. (1992)
  regressions for the legs, Winter (1990) proportions for the upper body.
* :func:`bsp_2d_from_3d` — merge to the 14-segment sagittal model (thesis Table 3.5).
* :func:`bsp_de_leva` / :func:`bsp_trial` — de Leva (1996) for subjects with mass and height only.

References
----------
Vaughan, C. L., Davis, B. L., O'Connor, J. C. (1992). *Dynamics of Human Gait*. Human Kinetics.
Winter, D. A. (1990). *Biomechanics and Motor Control of Human Movement*, 2nd ed. Wiley.
de Leva, P. (1996). Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters.
*J. Biomech.* 29(9), 1223–1230.
Laananen, D. H. et al. (1983). Computer simulation of an aircraft seat and occupant in a crash
environment. DOT/FAA/CT-82/33 (cited by the thesis; not available to us).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any, Literal

import numpy as np

from gaitlib.core.errors import GaitlibError

__all__ = [
    "AnthropometryError",
    "UnknownSegmentError",
    "Measurement",
    "Subject",
    "SegmentBSP",
    "BodyParameters",
    "MergeRule",
    "BSPDifference",
    "BSPComparison",
    "ThesisGeometry",
    "TrialGeometry",
    "thesis_subject",
    "thesis_geometry",
    "thesis_table_3_4",
    "thesis_table_3_5",
    "bsp_thesis_3d",
    "vaughan_lower_limb",
    "merge_segments",
    "bsp_2d_from_3d",
    "THESIS_2D_RULES",
    "TRIAL_2D_RULES",
    "bsp_de_leva",
    "trial_geometry",
    "bsp_trial",
    "compare_bsp",
    "segment_axis",
]

Sex = Literal["male", "female"]


class AnthropometryError(GaitlibError, ValueError):
    """Bad anthropometric input (non-positive mass, bad shape, unknown sex, …)."""


class UnknownSegmentError(GaitlibError, KeyError):
    """A segment name that the body-parameter set does not contain."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


# ---------------------------------------------------------------------------------------------
# table loading
# ---------------------------------------------------------------------------------------------


@cache
def _table(name: str) -> dict[str, Any]:
    path = resources.files("gaitlib") / "tables" / name
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as exc:  # pragma: no cover - packaging error
        raise AnthropometryError(f"BSP table file gaitlib/tables/{name} is missing") from exc


def _positive(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise AnthropometryError(f"{what} must be a positive finite number, got {value!r}")
    return value


# ---------------------------------------------------------------------------------------------
# subject
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Measurement:
    """One anthropometric measurement (thesis Table 3.2 / Vaughan et al. 1992, Fig. 3.2)."""

    symbol: str
    description: str
    value: float
    unit: str


@dataclass(frozen=True)
class Subject:
    """A subject described by height and the Vaughan measurements A1…A20.

    Attributes
    ----------
    name : str
    height_m : float
        Standing height [m].
    measurements : tuple of Measurement
        ``A1`` (total mass, kg) … ``A20``; lengths in metres.
    citation : str
    """

    name: str
    height_m: float
    measurements: tuple[Measurement, ...]
    citation: str = ""

    def __post_init__(self) -> None:
        _positive(self.height_m, f"subject {self.name!r}: height_m")
        for m in self.measurements:
            _positive(m.value, f"subject {self.name!r}: measurement {m.symbol}")

    def __getitem__(self, symbol: str) -> float:
        """Value of measurement ``symbol`` (e.g. ``"A3"``) in SI units."""
        for m in self.measurements:
            if m.symbol == symbol:
                return m.value
        raise KeyError(f"subject {self.name!r} has no measurement {symbol!r}")

    @property
    def total_mass_kg(self) -> float:
        """Total body mass A1 [kg]."""
        return self["A1"]


def thesis_subject() -> Subject:
    """The thesis subject: thesis Table 3.2 (A1…A20) and height 1.82 m (Section 3.1.1).

    Examples
    --------
    >>> s = thesis_subject()
    >>> s.total_mass_kg, s.height_m, s["A3"]
    (85.0, 1.82, 0.405)
    """
    t = _table("thesis_table_3_2.toml")
    meas = tuple(
        Measurement(sym, str(desc), float(val), str(unit))
        for sym, (desc, val, unit) in t["measurements"].items()
    )
    return Subject(t["subject"], float(t["height_m"]), meas, t["citation"])


# ---------------------------------------------------------------------------------------------
# segment parameters
# ---------------------------------------------------------------------------------------------


def _vec3(value: Any, what: str) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (3,):
        raise AnthropometryError(f"{what} must have shape (3,), got {np.shape(value)}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class SegmentBSP:
    """Inertial parameters of one rigid segment.

    Attributes
    ----------
    name : str
        Segment name, e.g. ``"thigh_r"`` (thesis Table 3.1 segments, side suffix ``_r``/``_l``).
    mass_kg : float
        Segment mass [kg], > 0.
    length_m : float
        Proximal-to-distal joint distance [m]; NaN where a table does not give it
        (pelvis and torso of thesis Table 3.4, "see Figure 3.7").
    com_local_m : ndarray, shape (3,)
        COM in the segment frame (origin at the proximal joint, lab-aligned axes in the
        reference posture) [m].  Thesis notation r'_G = (x'_G, y'_G, z'_G).
    inertia_principal_kgm2 : ndarray, shape (3,)
        Principal moments of inertia about the COM along X', Y', Z' [kg m²] (thesis I'_X,
        I'_Y, I'_Z).  NaN marks a value a table does not give (Table 3.5 gives I'_Y only).
    """

    name: str
    mass_kg: float
    length_m: float
    com_local_m: np.ndarray
    inertia_principal_kgm2: np.ndarray

    def __post_init__(self) -> None:
        if not self.name:
            raise AnthropometryError("segment name must be a non-empty string")
        object.__setattr__(self, "mass_kg", _positive(self.mass_kg, f"segment {self.name!r}: mass_kg"))
        length = float(self.length_m)
        if not math.isnan(length) and length <= 0.0:
            raise AnthropometryError(f"segment {self.name!r}: length_m must be > 0 or NaN, got {length}")
        object.__setattr__(self, "length_m", length)
        object.__setattr__(self, "com_local_m", _vec3(self.com_local_m, f"segment {self.name!r}: com_local_m"))
        inertia = _vec3(self.inertia_principal_kgm2, f"segment {self.name!r}: inertia_principal_kgm2")
        if np.any(inertia[~np.isnan(inertia)] < 0.0):
            raise AnthropometryError(f"segment {self.name!r}: principal inertias must be >= 0, got {inertia}")
        object.__setattr__(self, "inertia_principal_kgm2", inertia)

    def __repr__(self) -> str:
        c = np.array2string(self.com_local_m, precision=4)
        i = np.array2string(self.inertia_principal_kgm2, precision=5)
        return f"SegmentBSP({self.name!r}, m={self.mass_kg:.3f} kg, L={self.length_m:.3f} m, com={c}, I={i})"


@dataclass(frozen=True, eq=False)
class BodyParameters:
    """An ordered, named collection of :class:`SegmentBSP`.

    Supports ``len``, iteration (in table order), ``bsp["thigh_r"]`` and ``"thigh_r" in bsp``.

    Attributes
    ----------
    segments : tuple of SegmentBSP
    source : str
        Citation / provenance of the numbers.
    notes : tuple of str
        Processing notes (e.g. renormalisation of a published mass table).
    """

    segments: tuple[SegmentBSP, ...]
    source: str = ""
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        names = [s.name for s in self.segments]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise AnthropometryError(f"duplicate segment names in BodyParameters: {sorted(dup)}")
        if not names:
            raise AnthropometryError("BodyParameters needs at least one segment")

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self) -> Iterator[SegmentBSP]:
        return iter(self.segments)

    def __contains__(self, name: object) -> bool:
        return any(s.name == name for s in self.segments)

    def __getitem__(self, name: str) -> SegmentBSP:
        for s in self.segments:
            if s.name == name:
                return s
        raise UnknownSegmentError(
            f"unknown segment {name!r}; this set ({self.source or 'unnamed'}) has {self.names}"
        )

    @property
    def names(self) -> tuple[str, ...]:
        """Segment names in order."""
        return tuple(s.name for s in self.segments)

    @property
    def total_mass_kg(self) -> float:
        """Sum of the segment masses [kg] (for Table 3.4 as printed: 73.999 kg)."""
        return float(sum(s.mass_kg for s in self.segments))


def segment_axis(name: str) -> np.ndarray:
    """Unit vector from the proximal towards the distal joint in the reference posture.

    Used to place COMs and distal joints of the vertical segments: pelvis, arms, forearms,
    hands, thighs and shanks point down (−Z); torso, neck, head, trunk and HAT point up (+Z);
    forefeet and one-segment feet point forward (+X).  Hindfeet are inclined (see
    :meth:`ThesisGeometry.hindfoot_axis`) and raise here.

    Parameters
    ----------
    name : str
        Segment name (side suffix optional).

    Returns
    -------
    ndarray, shape (3,)
    """
    kind = name.removesuffix("_r").removesuffix("_l")
    if kind in {"pelvis", "arm", "forearm", "hand", "thigh", "shank"}:
        return np.array([0.0, 0.0, -1.0])
    if kind in {"torso", "neck", "head", "trunk", "hat"}:
        return np.array([0.0, 0.0, 1.0])
    if kind in {"forefoot", "foot"}:
        return np.array([1.0, 0.0, 0.0])
    raise UnknownSegmentError(f"no reference-posture axis defined for segment {name!r}")


# ---------------------------------------------------------------------------------------------
# thesis tables as printed
# ---------------------------------------------------------------------------------------------


def thesis_table_3_4() -> BodyParameters:
    """Thesis Table 3.4 (3D model, 18 segments) exactly as printed, converted to SI.

    Missing offsets ("--") are 0; the pelvis and torso lengths ("see Figure 3.7") are NaN.
    The printed masses sum to 73.999 kg ≈ 74.0 kg although the subject weighs 85 kg
    (Table 3.2); this is kept, and exposed by :attr:`BodyParameters.total_mass_kg`.

    Returns
    -------
    BodyParameters
        Segment order of thesis Table 3.1.

    Examples
    --------
    >>> round(thesis_table_3_4().total_mass_kg, 3)
    73.999
    """
    t = _table("thesis_table_3_4.toml")
    k = float(t["inertia_scale"])
    segs = tuple(
        SegmentBSP(name, m, length, (x, y, z), (k * ix, k * iy, k * iz))
        for name, (length, x, y, z, m, ix, iy, iz) in t["segments"].items()
    )
    return BodyParameters(segs, t["citation"], ("printed masses sum to 74.0 kg, not 85 kg",))


def thesis_table_3_5() -> BodyParameters:
    """Thesis Table 3.5 (2D model, 14 segments) exactly as printed, converted to SI.

    Only x'_G, z'_G and I'_Y are printed: y'_G is 0 and I'_X, I'_Z are NaN.

    Returns
    -------
    BodyParameters
    """
    t = _table("thesis_table_3_5.toml")
    k = float(t["inertia_scale"])
    segs = tuple(
        SegmentBSP(name, m, length, (x, 0.0, z), (math.nan, k * iy, math.nan))
        for name, (length, x, z, m, iy) in t["segments"].items()
    )
    return BodyParameters(segs, t["citation"])


# ---------------------------------------------------------------------------------------------
# thesis reference geometry
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ThesisGeometry:
    """Reference-posture geometry of the thesis models that is not a segment length [m].

    Attributes
    ----------
    pelvis_drop_m, hip_forward_m : float
        Hip-joint centre line below / in front of the lumbar joint J1 (thesis Table A.1).
    hip_half_width_m : float
        Hip-joint centre from the mid-sagittal plane, 0.344·A2 (thesis Table A.1).
    torso_length_m : float
        J1 → J4 (lower neck joint); Table 3.5 trunk length minus the pelvis drop.
    shoulder_half_width_m, shoulder_drop_m : float
        Shoulder joint centres relative to J4 (assumed; Fig. 3.7 is not in the text).
    ankle_height_m, mtp_height_m : float
        Ankle (malleolus height A15) and MTP joint centre heights above the floor.
    """

    pelvis_drop_m: float
    hip_forward_m: float
    hip_half_width_m: float
    torso_length_m: float
    shoulder_half_width_m: float
    shoulder_drop_m: float
    ankle_height_m: float
    mtp_height_m: float

    def hindfoot_axis(self, hindfoot_length_m: float) -> np.ndarray:
        """Unit vector ankle → MTP joint in the reference posture (foot flat), shape (3,)."""
        drop = self.ankle_height_m - self.mtp_height_m
        if not 0.0 <= drop < hindfoot_length_m:
            raise AnthropometryError(
                f"hindfoot length {hindfoot_length_m} m must exceed the ankle-MTP height drop {drop} m"
            )
        return np.array([math.sqrt(hindfoot_length_m**2 - drop**2), 0.0, -drop]) / hindfoot_length_m


def thesis_geometry(subject: Subject | None = None) -> ThesisGeometry:
    """Reference geometry of the thesis models (``gaitlib/tables/thesis_geometry.toml``).

    Parameters
    ----------
    subject : Subject, optional
        Supplies A2 (ASIS breadth → hip half width) and A15 (ankle height); default
        :func:`thesis_subject`.
    """
    s = subject or thesis_subject()
    t = _table("thesis_geometry.toml")
    return ThesisGeometry(
        pelvis_drop_m=float(t["pelvis_drop_m"]),
        hip_forward_m=float(t["hip_forward_m"]),
        hip_half_width_m=float(t["hip_half_width_per_asis_breadth"]) * s["A2"],
        torso_length_m=float(t["torso_length_m"]),
        shoulder_half_width_m=float(t["shoulder_half_width_m"]),
        shoulder_drop_m=float(t["shoulder_drop_m"]),
        ankle_height_m=s["A15"],
        mtp_height_m=float(t["mtp_height_m"]),
    )


# ---------------------------------------------------------------------------------------------
# segment merging (parallel-axis theorem)
# ---------------------------------------------------------------------------------------------


def merge_segments(
    name: str,
    parts: Sequence[tuple[SegmentBSP, np.ndarray | Sequence[float]]],
    *,
    length_m: float,
) -> SegmentBSP:
    """Lump rigidly connected segments into one body.

    Mass is summed, the COM is the mass-weighted mean and the inertia about the new COM is
    ``Σ [I_i + m_i (|d_i|² E − d_i d_iᵀ)]`` with ``d_i`` the offset of part *i*'s COM from the
    new COM (parallel-axis theorem).  All part frames are assumed parallel (reference posture).

    Parameters
    ----------
    name : str
        Name of the merged segment.
    parts : sequence of (SegmentBSP, origin)
        Each part with the position [m], shape (3,), of its frame origin in the merged frame.
    length_m : float
        Length of the merged segment [m].

    Returns
    -------
    SegmentBSP
        Principal inertias are the diagonal of the merged tensor; products of inertia (zero
        when the part COMs are collinear with an axis, as for vertical chains) are dropped.
        The Y-Y moment, the only one a sagittal model uses, is exact.
    """
    if not parts:
        raise AnthropometryError(f"merge {name!r}: no parts given")
    masses = np.array([p.mass_kg for p, _ in parts])
    coms = np.array([_vec3(o, f"merge {name!r}: origin of {p.name!r}") + p.com_local_m for p, o in parts])
    total = float(masses.sum())
    com = masses @ coms / total
    inertia = np.zeros((3, 3))
    for (p, _), m, c in zip(parts, masses, coms):
        if np.any(np.isnan(p.inertia_principal_kgm2)):
            raise AnthropometryError(f"merge {name!r}: part {p.name!r} has unknown (NaN) inertia")
        d = c - com
        inertia += np.diag(p.inertia_principal_kgm2) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return SegmentBSP(name, total, length_m, com, np.diag(inertia).copy())


@dataclass(frozen=True)
class MergeRule:
    """How one sagittal-model segment is made of 3D segments.

    Attributes
    ----------
    name : str
        Name of the merged segment.
    parts : tuple of (str, str)
        ``(segment, attach)`` in order; ``attach`` is ``"base"`` for the first part,
        ``"origin_of_prev"`` (same origin as the previous part, e.g. torso on pelvis at J1) or
        ``"distal_of_prev"`` (at the previous part's distal joint, e.g. hand on forearm).
    frame : str
        ``"origin"``: the merged frame sits at the first part's origin; ``"distal_of_first"``:
        at the first part's distal joint (2D trunk frame at the hip, below the pelvis origin J1).
    """

    name: str
    parts: tuple[tuple[str, str], ...]
    frame: Literal["origin", "distal_of_first"] = "origin"


def _rule(name: str, *parts: tuple[str, str], frame: Literal["origin", "distal_of_first"] = "origin") -> MergeRule:
    return MergeRule(name, tuple(parts), frame)


#: Thesis Section 3.1.2 / Table 3.5: pelvis+torso → trunk (frame at the hip), neck+head → head,
#: forearm+hand → forearm; the other segments are kept.
THESIS_2D_RULES: tuple[MergeRule, ...] = (
    _rule("trunk", ("pelvis", "base"), ("torso", "origin_of_prev"), frame="distal_of_first"),
    _rule("head", ("neck", "base"), ("head", "distal_of_prev")),
    _rule("arm_r", ("arm_r", "base")),
    _rule("forearm_r", ("forearm_r", "base"), ("hand_r", "distal_of_prev")),
    _rule("arm_l", ("arm_l", "base")),
    _rule("forearm_l", ("forearm_l", "base"), ("hand_l", "distal_of_prev")),
    *(_rule(f"{s}_{side}", (f"{s}_{side}", "base")) for side in "rl" for s in ("thigh", "shank", "hindfoot", "forefoot")),
)

#: Reduced sagittal model of the trial: pelvis+HAT → trunk (frame at the hip); legs kept.
TRIAL_2D_RULES: tuple[MergeRule, ...] = (
    _rule("trunk", ("pelvis", "base"), ("hat", "origin_of_prev"), frame="distal_of_first"),
    *(_rule(f"{s}_{side}", (f"{s}_{side}", "base")) for side in "rl" for s in ("thigh", "shank", "foot")),
)

_LEG_KINDS = ("thigh", "shank", "hindfoot", "forefoot", "foot")


def _averaged_legs(bsp: BodyParameters) -> BodyParameters:
    segs = []
    for s in bsp:
        kind, _, side = s.name.rpartition("_")
        other = f"{kind}_{'l' if side == 'r' else 'r'}"
        if kind in _LEG_KINDS and side in "rl" and other in bsp:
            o = bsp[other]
            mirror = np.array([1.0, -1.0, 1.0])
            segs.append(
                SegmentBSP(
                    s.name,
                    0.5 * (s.mass_kg + o.mass_kg),
                    0.5 * (s.length_m + o.length_m),
                    0.5 * (s.com_local_m + mirror * o.com_local_m),
                    0.5 * (s.inertia_principal_kgm2 + o.inertia_principal_kgm2),
                )
            )
        else:
            segs.append(s)
    return BodyParameters(tuple(segs), bsp.source, bsp.notes)


def bsp_2d_from_3d(
    bsp3d: BodyParameters,
    *,
    rules: Sequence[MergeRule] = THESIS_2D_RULES,
    pelvis_drop_m: float | None = None,
    torso_length_m: float | None = None,
    average_legs: bool = False,
) -> BodyParameters:
    """Adapt a 3D BSP set to a sagittal model by merging segments (thesis Section 3.3, Table 3.5).

    With the default rules the thesis 2D model (Section 3.1.2) is obtained: pelvis+torso →
    trunk (frame origin at the hip-joint centre line), neck+head → head, forearm+hand →
    forearm; arms, thighs, shanks, hindfeet and forefeet are kept (14 segments).  Masses are
    summed, COMs mass-weighted and inertias combined with the parallel-axis theorem
    (:func:`merge_segments`).  COMs are projected on the sagittal plane (y'_G = 0).

    Parameters
    ----------
    bsp3d : BodyParameters
        3D set with at least the segments named in ``rules``.
    rules : sequence of MergeRule
        :data:`THESIS_2D_RULES` (default) or :data:`TRIAL_2D_RULES`.
    pelvis_drop_m, torso_length_m : float, optional
        Lengths used where ``bsp3d`` has NaN (Table 3.4 pelvis/torso); default from
        :func:`thesis_geometry` (0.275 m and 0.293 m).
    average_legs : bool
        Average left and right leg segments first (mirroring y'_G), as the thesis did for
        the leg rows of Table 3.5 (thigh 8.565 kg = mean of 8.684 and 8.446 kg).

    Returns
    -------
    BodyParameters

    Notes
    -----
    The thesis's Table 3.5 is not a consistent parallel-axis merge of Table 3.4: its merged
    I'_Y equal ``Σ I'_Y,i + Σ m_i d_i²`` with the Steiner term (kg m²) added to values printed
    in 1e-2 kg m² — trunk 13.450 + 37.190 + 0.672 = 51.312, forearm 0.964 + 0.146 + 0.014 =
    1.124 — so the transfer term is 100 times too small; a consistent merge gives a trunk
    I'_Y of 1.179 kg m² (117.9e-2).  Its leg rows are left/right means (``average_legs``),
    its left forearm repeats the right COM and inertia although the left forearm is 0.028 m
    longer, and its hindfoot (x'_G, z'_G) = (−0.016, −0.009) looks like Table 3.4's
    (x'_G, y'_G) rather than its z'_G = −0.045.
    """
    geo = thesis_geometry()
    fallback = {
        "pelvis": geo.pelvis_drop_m if pelvis_drop_m is None else _positive(pelvis_drop_m, "pelvis_drop_m"),
        "torso": geo.torso_length_m if torso_length_m is None else _positive(torso_length_m, "torso_length_m"),
    }
    src = _averaged_legs(bsp3d) if average_legs else bsp3d

    def length(seg: SegmentBSP) -> float:
        if math.isnan(seg.length_m):
            if seg.name not in fallback:
                raise AnthropometryError(f"segment {seg.name!r} has no length; cannot place its distal joint")
            return fallback[seg.name]
        return seg.length_m

    out: list[SegmentBSP] = []
    for rule in rules:
        placed: list[tuple[SegmentBSP, np.ndarray]] = []
        prev_origin = np.zeros(3)
        prev: SegmentBSP | None = None
        for seg_name, attach in rule.parts:
            seg = src[seg_name]
            if attach == "base":
                origin = np.zeros(3)
            elif prev is None:
                raise AnthropometryError(f"merge rule {rule.name!r}: first part must attach as 'base'")
            elif attach == "origin_of_prev":
                origin = prev_origin
            elif attach == "distal_of_prev":
                origin = prev_origin + length(prev) * segment_axis(prev.name)
            else:
                raise AnthropometryError(f"merge rule {rule.name!r}: unknown attach {attach!r}")
            placed.append((seg, origin))
            prev, prev_origin = seg, origin
        first = placed[0][0]
        shift = length(first) * segment_axis(first.name) if rule.frame == "distal_of_first" else np.zeros(3)
        placed = [(s, o - shift) for s, o in placed]
        if len(placed) == 1:
            merged = placed[0][0]
            total_len = merged.length_m
        else:
            # length: from the merged frame origin to the far end of the last part
            last, last_o = placed[-1]
            total_len = float(np.linalg.norm(last_o + length(last) * segment_axis(last.name)))
            merged = merge_segments(rule.name, placed, length_m=total_len)
        com = merged.com_local_m * np.array([1.0, 0.0, 1.0])
        out.append(SegmentBSP(rule.name, merged.mass_kg, total_len, com, merged.inertia_principal_kgm2))
    note = "sagittal merge (parallel-axis theorem) of " + (bsp3d.source or "3D set")
    return BodyParameters(tuple(out), note, bsp3d.notes + (("legs averaged L/R",) if average_legs else ()))


# ---------------------------------------------------------------------------------------------
# thesis 3D BSP: Vaughan (legs) + Winter (upper body)
# ---------------------------------------------------------------------------------------------

SIDE_SYMBOLS = {  # (thigh L, thigh C, calf L, calf C, foot L, malleolus height, malleolus width, foot breadth)
    "r": ("A3", "A5", "A7", "A9", "A13", "A15", "A17", "A19"),
    "l": ("A4", "A6", "A8", "A10", "A14", "A16", "A18", "A20"),
}

_THESIS_SEGMENTS = (
    "pelvis", "torso", "neck", "head",
    "arm_r", "forearm_r", "hand_r", "arm_l", "forearm_l", "hand_l",
    "thigh_r", "shank_r", "hindfoot_r", "forefoot_r", "thigh_l", "shank_l", "hindfoot_l", "forefoot_l",
)  # fmt: skip


def vaughan_lower_limb(subject: Subject, *, side: Literal["r", "l"]) -> dict[str, tuple[float, float, np.ndarray]]:
    """Vaughan et al. (1992) regressions for one leg (``gaitlib/tables/vaughan_1992.toml``).

    Parameters
    ----------
    subject : Subject
        Supplies A1 and the side's lengths, circumferences and foot dimensions (Table 3.2).
    side : {"r", "l"}

    Returns
    -------
    dict
        ``{"thigh" | "calf" | "foot": (mass_kg, com_fraction, inertia_principal_kgm2 (3,))}``;
        inertia along the segment axes X', Y', Z' (thigh/calf: abduction, flexion, rotation;
        foot, whose long axis is X': rotation, flexion, abduction).  COM fraction from the
        proximal end (hip, knee, heel).

    Examples
    --------
    With A1 = 74 kg the regressions reproduce the printed lower-limb inertias of thesis
    Table 3.4 (in 1e-2 kg m²):

    >>> import dataclasses
    >>> s = thesis_subject()
    >>> s74 = dataclasses.replace(s, measurements=(Measurement("A1", "mass", 74.0, "kg"),) + s.measurements[1:])
    >>> [round(float(100 * i), 3) for i in vaughan_lower_limb(s74, side="r")["calf"][2]]
    [5.258, 5.102, 0.439]
    """
    if side not in ("r", "l"):
        raise AnthropometryError(f"side must be 'r' or 'l', got {side!r}")
    v = _table("vaughan_1992.toml")
    a1 = subject.total_mass_kg
    lt, ct, lc, cc, lf, hm, wm, bf = (subject[s] for s in SIDE_SYMBOLS[side])

    def mass(kind: str, geom: float) -> float:
        c = v["mass"][kind]
        return c["a"] * a1 + c["b"] * geom + c["c"]

    def inertia(kind: str, flex: float, abd: float, rot: float) -> dict[str, float]:
        c = v["inertia"][kind]
        return {
            "flexion": c["flexion"]["k"] * a1 * flex + c["flexion"]["c"],
            "abduction": c["abduction"]["k"] * a1 * abd + c["abduction"]["c"],
            "rotation": c["rotation"]["k"] * a1 * rot + c["rotation"]["c"],
        }

    out = {}
    for kind, length, circ in (("thigh", lt, ct), ("calf", lc, cc)):
        form = length**2 + 0.076 * circ**2
        i = inertia(kind, form, form, circ**2)
        # long segments: abduction about X (AP), flexion about Y (ML), rotation about Z
        out[kind] = (mass(kind, length * circ**2), v["com_fraction"][kind], np.array([i["abduction"], i["flexion"], i["rotation"]]))
    i = inertia("foot", 4 * hm**2 + 3 * lf**2, 4 * bf**2 + 3 * lf**2, hm**2 + bf**2)
    # foot: long axis X -> rotation (inversion/eversion) about X, flexion about Y, abduction about Z
    # mass: foot length x malleolus height x malleolus width (Vaughan et al. 1992)
    out["foot"] = (mass("foot", lf * hm * wm), v["com_fraction"]["foot"], np.array([i["rotation"], i["flexion"], i["abduction"]]))
    return out


@cache
def de_leva_rows(sex: str) -> dict[str, Any]:
    t = _table("de_leva_1996.toml")
    if sex not in ("male", "female"):
        raise AnthropometryError(f"sex must be 'male' or 'female', got {sex!r}")
    return t[sex]


def _de_leva_trunk_radii_per_stature(parts: Sequence[str]) -> np.ndarray:
    """Radii of gyration / stature of stacked de Leva trunk sub-segments (male mean subject)."""
    rows = de_leva_rows("male")
    h = rows["stature_mm"]
    placed = []
    z = 0.0
    for part in parts:  # stacked bottom-up; each sub-segment's origin at its lower end
        length, mass_pct, com_pct, rs, rt, rl = rows[part]
        L = length / h
        m = mass_pct / 100.0
        inertia = m * (np.array([rs, rt, rl]) / 100.0 * L) ** 2
        seg = SegmentBSP(part, m, L, (0.0, 0.0, (1.0 - com_pct / 100.0) * L), inertia)
        placed.append((seg, np.array([0.0, 0.0, z])))
        z += L
    merged = merge_segments("+".join(parts), placed, length_m=z)
    return np.sqrt(merged.inertia_principal_kgm2 / merged.mass_kg)


def bsp_thesis_3d(
    subject: Subject | None = None,
    *,
    lengths: Mapping[str, float] | None = None,
    geometry: ThesisGeometry | None = None,
) -> BodyParameters:
    """BSP of the 18-segment thesis model re-derived from the published regressions.

    Lower limbs: Vaughan et al. (1992) regressions on A1…A20 (thigh, calf, foot masses from
    total mass, lengths and circumferences; COM ratios; moments of inertia).  The Vaughan foot
    is split into hindfoot / forefoot with the 0.8 / 0.2 mass ratio of thesis Table 3.4.
    Upper body: Winter (1990) mass and COM fractions with de Leva (1996) radii of gyration
    (``gaitlib/tables/winter_1990_upper_body.toml``), as the thesis (Section 3.1.1) follows
    Winter (1990) / Laananen et al. (1983).  The upper-body masses are rescaled so that the
    18 masses sum exactly to A1 (85 kg): Winter's upper-body fractions add up to 0.678 and the
    Vaughan legs give 27.64 kg, so the raw sum would be 85.27 kg (factor 0.9954 applied to the
    upper body only).

    Parameters
    ----------
    subject : Subject, optional
        Default :func:`thesis_subject`.
    lengths : mapping, optional
        Joint-to-joint segment lengths [m].  Default: the printed lengths of thesis Table 3.4
        (means over the capture), with the pelvis = ``geometry.pelvis_drop_m`` (0.275 m) and
        torso = ``geometry.torso_length_m`` (0.293 m).  The regressions themselves use the
        A-measurements of the subject.
    geometry : ThesisGeometry, optional
        Default :func:`thesis_geometry` (``subject``); gives the hindfoot inclination.

    Returns
    -------
    BodyParameters
        Order of thesis Table 3.1.

    Notes
    -----
    Expect large differences from Table 3.4 (see :func:`compare_bsp`): its masses sum to
    74.0 kg, its lower-limb inertias are reproduced by the Vaughan regressions only with
    A1 = 74 kg, and its upper-body split (pelvis 12.9 kg, torso 22.7 kg) differs from Winter's
    segment boundaries (abdomen+pelvis 0.281·M, thorax 0.216·M).
    """
    subject = subject or thesis_subject()
    geometry = geometry or thesis_geometry(subject)
    table_lengths = {s.name: s.length_m for s in thesis_table_3_4()}
    table_lengths.update(pelvis=geometry.pelvis_drop_m, torso=geometry.torso_length_m)
    if lengths:
        unknown = set(lengths) - set(_THESIS_SEGMENTS)
        if unknown:
            raise UnknownSegmentError(f"lengths given for unknown segments {sorted(unknown)}")
        table_lengths.update({k: _positive(v, f"length of {k!r}") for k, v in lengths.items()})
    L = table_lengths
    total = subject.total_mass_kg
    fs = _table("vaughan_1992.toml")["foot_split"]
    hf = float(fs["hindfoot_mass_fraction"])

    lower: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
    for side in "rl":
        leg = vaughan_lower_limb(subject, side=side)
        for kind, vkind in (("thigh", "thigh"), ("shank", "calf")):
            m, c, i = leg[vkind]
            name = f"{kind}_{side}"
            lower[name] = (m, c * L[name] * segment_axis(name), i)
        m, _, i = leg["foot"]
        name = f"hindfoot_{side}"
        axis = geometry.hindfoot_axis(L[name])
        lower[name] = (hf * m, float(fs["hindfoot_com_fraction"]) * L[name] * axis, hf * i)
        name = f"forefoot_{side}"
        lower[name] = ((1 - hf) * m, float(fs["forefoot_com_fraction"]) * L[name] * segment_axis(name), (1 - hf) * i)
    lower_mass = sum(v[0] for v in lower.values())

    w = _table("winter_1990_upper_body.toml")["segments"]
    upper_names = [n for n in _THESIS_SEGMENTS if n not in lower]
    kinds = {n: n.removesuffix("_r").removesuffix("_l") for n in upper_names}
    raw_upper = sum(w[kinds[n]]["mass_fraction"] for n in upper_names) * total
    scale = (total - lower_mass) / raw_upper
    if scale <= 0:
        raise AnthropometryError(f"Vaughan leg masses ({lower_mass:.2f} kg) exceed the total mass {total} kg")
    upper: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
    for n in upper_names:
        row = w[kinds[n]]
        m = row["mass_fraction"] * total * scale
        if row["radii_source"] == "length":
            radii = np.array(row["radii"]) * L[n]
        else:
            radii = _de_leva_trunk_radii_per_stature(row["de_leva_parts"]) * subject.height_m
        upper[n] = (m, row["com_fraction"] * L[n] * segment_axis(n), m * radii**2)

    both = upper | lower
    segs = tuple(SegmentBSP(n, both[n][0], L[n], both[n][1], both[n][2]) for n in _THESIS_SEGMENTS)
    note = (
        f"upper-body Winter masses scaled by {scale:.4f} so that segment masses sum to A1 = {total} kg",
    )
    return BodyParameters(segs, "Vaughan et al. (1992) legs + Winter (1990) / de Leva (1996) upper body", note)


# ---------------------------------------------------------------------------------------------
# de Leva (1996): mass + height only
# ---------------------------------------------------------------------------------------------

_DE_LEVA_SEGMENTS = (
    ("head", "head"), ("trunk_upper", "upper_trunk"), ("trunk_middle", "middle_trunk"), ("pelvis", "lower_trunk"),
    ("arm_r", "upper_arm"), ("forearm_r", "forearm"), ("hand_r", "hand"),
    ("arm_l", "upper_arm"), ("forearm_l", "forearm"), ("hand_l", "hand"),
    ("thigh_r", "thigh"), ("shank_r", "shank"), ("foot_r", "foot"),
    ("thigh_l", "thigh"), ("shank_l", "shank"), ("foot_l", "foot"),
)  # fmt: skip


def bsp_de_leva(
    mass_kg: float,
    height_m: float,
    *,
    sex: Sex = "male",
    lengths: Mapping[str, float] | None = None,
    ankle_height_m: float | None = None,
    heel_offset_m: float | None = None,
) -> BodyParameters:
    """de Leva (1996) adjusted Zatsiorsky–Seluyanov parameters (Table 4) for mass and height.

    Sixteen segments: head (CERV→vertex), trunk_upper (XYPH→SUPR), trunk_middle (OMPH→XYPH),
    pelvis (= de Leva lower trunk, OMPH→MIDH; frame origin at the lumbar level), arms,
    forearms, hands, thighs, shanks (KJC→LMAL) and feet.  Frame origins are at the joint nearer
    the pelvis; trunk segments point up, limbs down, feet forward (foot frame at the ankle,
    heel at ``(−heel_offset, 0, −ankle_height)``, toe tip ``length`` ahead of the heel).

    Parameters
    ----------
    mass_kg, height_m : float
        Subject mass [kg] and stature [m] (> 0).
    sex : {"male", "female"}
    lengths : mapping, optional
        Segment lengths [m] overriding de Leva's mean lengths scaled by ``height_m / stature``.
    ankle_height_m, heel_offset_m : float, optional
        Foot geometry; defaults 0.039·height (Drillis & Contini 1966) and 0.2·foot length
        (assumed).

    Returns
    -------
    BodyParameters
        Masses are the de Leva percentages renormalised to sum to exactly 100 % (the female
        column sums to 99.99 %), so the segment masses sum to ``mass_kg``.

    Notes
    -----
    Radii of gyration: de Leva "sagittal" → about X (antero-posterior axis), "transverse" →
    about Y (medio-lateral), "longitudinal" → about Z; for the foot the long axis is X, so
    longitudinal → X and sagittal → Z.
    """
    mass_kg = _positive(mass_kg, "mass_kg")
    height_m = _positive(height_m, "height_m")
    rows = de_leva_rows(sex)
    geo = _table("de_leva_1996.toml")["geometry"]
    scale_len = height_m / (rows["stature_mm"] / 1000.0)
    names = [n for n, _ in _DE_LEVA_SEGMENTS]
    if lengths:
        unknown = set(lengths) - set(names)
        if unknown:
            raise UnknownSegmentError(f"lengths given for unknown de Leva segments {sorted(unknown)}; known: {names}")
    pct_sum = sum(rows[row][1] for _, row in _DE_LEVA_SEGMENTS)
    segs = []
    for name, row in _DE_LEVA_SEGMENTS:
        length_mm, mass_pct, com_pct, rs, rt, rl = rows[row]
        L = _positive(lengths[name], f"length of {name!r}") if lengths and name in lengths else length_mm / 1000.0 * scale_len
        m = mass_kg * mass_pct / pct_sum
        c = com_pct / 100.0
        if row == "foot":
            h = ankle_height_m if ankle_height_m is not None else geo["ankle_height_per_stature"] * height_m
            a = heel_offset_m if heel_offset_m is not None else geo["heel_offset_per_foot_length"] * L
            com = np.array([-a + c * L, 0.0, -h])
            radii = np.array([rl, rt, rs]) / 100.0 * L
        else:
            if row in ("head", "upper_trunk", "middle_trunk"):
                # de Leva measures from the upper end; our origin is the lower end, axis up
                com = (1.0 - c) * L * np.array([0.0, 0.0, 1.0])
            else:
                com = c * L * segment_axis(name)
            radii = np.array([rs, rt, rl]) / 100.0 * L
        segs.append(SegmentBSP(name, m, L, com, m * radii**2))
    notes = (f"de Leva {sex} percentages renormalised from {pct_sum:.2f} % to 100 %",)
    return BodyParameters(tuple(segs), f"de Leva (1996) Table 4, {sex}", notes)


@dataclass(frozen=True)
class TrialGeometry:
    """Segment lengths and reference-posture geometry of the reduced trial model [m].

    These are model *parameters*: defaults come from :func:`trial_geometry` (de Leva lengths
    scaled by stature) and are meant to be replaced by values fitted from markers.

    Attributes
    ----------
    pelvis_height_m : float
        Lumbar joint (OMPH level, pelvis/HAT joint) above the hip-joint centre line.
    hip_half_width_m : float
    thigh_length_m, shank_length_m, foot_length_m : float
    ankle_height_m, heel_offset_m : float
        Ankle joint centre above the floor / in front of the heel.
    middle_trunk_m, upper_trunk_m, cerv_above_supr_m, head_length_m : float
        HAT stack above the lumbar joint (de Leva sub-segments).
    shoulder_half_width_m : float
    arm_length_m, forearm_length_m, hand_length_m : float
    """

    pelvis_height_m: float
    hip_half_width_m: float
    thigh_length_m: float
    shank_length_m: float
    foot_length_m: float
    ankle_height_m: float
    heel_offset_m: float
    middle_trunk_m: float
    upper_trunk_m: float
    cerv_above_supr_m: float
    head_length_m: float
    shoulder_half_width_m: float
    arm_length_m: float
    forearm_length_m: float
    hand_length_m: float

    def __post_init__(self) -> None:
        for k, v in self.__dict__.items():
            _positive(v, f"TrialGeometry.{k}")


def trial_geometry(
    height_m: float,
    *,
    sex: Sex = "male",
    leg_length_m: float | None = None,
) -> TrialGeometry:
    """Default :class:`TrialGeometry` from stature (de Leva 1996 mean lengths, scaled).

    Parameters
    ----------
    height_m : float
        Stature [m].
    sex : {"male", "female"}
    leg_length_m : float, optional
        If given, thigh and shank are scaled together so that thigh + shank = leg length
        (read as hip-joint centre to malleolus; a leg length measured from the ASIS, as in
        Plug-in-Gait, is a few cm longer).  Knee and ankle widths of the trial serve the
        joint-centre estimation in :mod:`gaitlib.protocols.joint_centres`, not the BSP.
    """
    height_m = _positive(height_m, "height_m")
    rows = de_leva_rows(sex)
    geo = _table("de_leva_1996.toml")["geometry"]
    k = height_m / (rows["stature_mm"] / 1000.0)

    def L(row: str) -> float:
        return rows[row][0] / 1000.0 * k

    thigh, shank = L("thigh"), L("shank")
    if leg_length_m is not None:
        s = _positive(leg_length_m, "leg_length_m") / (thigh + shank)
        thigh, shank = thigh * s, shank * s
    foot = L("foot")
    return TrialGeometry(
        pelvis_height_m=L("lower_trunk"),
        hip_half_width_m=geo["hip_half_width_per_stature"] * height_m,
        thigh_length_m=thigh,
        shank_length_m=shank,
        foot_length_m=foot,
        ankle_height_m=geo["ankle_height_per_stature"] * height_m,
        heel_offset_m=geo["heel_offset_per_foot_length"] * foot,
        middle_trunk_m=L("middle_trunk"),
        upper_trunk_m=L("upper_trunk"),
        cerv_above_supr_m=rows["cerv_above_supr_mm"] / 1000.0 * k,
        head_length_m=L("head"),
        shoulder_half_width_m=geo["shoulder_half_width_per_stature"] * height_m,
        arm_length_m=L("upper_arm"),
        forearm_length_m=L("forearm"),
        hand_length_m=L("hand"),
    )


def bsp_trial(
    mass_kg: float,
    height_m: float,
    *,
    sex: Sex = "male",
    geometry: TrialGeometry | None = None,
) -> BodyParameters:
    """BSP of the reduced trial model: pelvis, HAT, thighs, shanks, feet (8 segments).

    de Leva (1996) segments (:func:`bsp_de_leva`) with the lengths of ``geometry``; the HAT
    (head + arms + trunk above the lumbar joint) is the parallel-axis merge of head, upper and
    middle trunk, arms, forearms and hands in the reference posture (arms hanging), frame
    origin at the lumbar joint.  With the pelvis separate the de Leva HAT is 49.1 % of the
    body mass (male); HAT + pelvis is 60.3 %, against Winter's (1990) HAT (which includes the
    pelvis, greater trochanter to shoulder) of 67.8 %.

    Parameters
    ----------
    mass_kg, height_m : float
        E.g. the trial subject, 55.33 kg and 1.720 m.
    sex : {"male", "female"}
    geometry : TrialGeometry, optional
        Default :func:`trial_geometry` (``height_m``, ``sex``).

    Returns
    -------
    BodyParameters
        Segments ``pelvis, hat, thigh_r, shank_r, foot_r, thigh_l, shank_l, foot_l``.
    """
    g = geometry or trial_geometry(height_m, sex=sex)
    lengths = {
        "pelvis": g.pelvis_height_m, "trunk_middle": g.middle_trunk_m, "trunk_upper": g.upper_trunk_m,
        "head": g.head_length_m,
        **{f"{k}_{s}": v for s in "rl" for k, v in (
            ("arm", g.arm_length_m), ("forearm", g.forearm_length_m), ("hand", g.hand_length_m),
            ("thigh", g.thigh_length_m), ("shank", g.shank_length_m), ("foot", g.foot_length_m))},
    }  # fmt: skip
    full = bsp_de_leva(mass_kg, height_m, sex=sex, lengths=lengths, ankle_height_m=g.ankle_height_m, heel_offset_m=g.heel_offset_m)
    supr = g.middle_trunk_m + g.upper_trunk_m
    parts: list[tuple[SegmentBSP, np.ndarray]] = [
        (full["trunk_middle"], np.zeros(3)),
        (full["trunk_upper"], np.array([0.0, 0.0, g.middle_trunk_m])),
        (full["head"], np.array([0.0, 0.0, supr + g.cerv_above_supr_m])),
    ]
    for side, sign in (("r", -1.0), ("l", 1.0)):
        shoulder = np.array([0.0, sign * g.shoulder_half_width_m, supr])
        parts += [
            (full[f"arm_{side}"], shoulder),
            (full[f"forearm_{side}"], shoulder - [0, 0, g.arm_length_m]),
            (full[f"hand_{side}"], shoulder - [0, 0, g.arm_length_m + g.forearm_length_m]),
        ]
    hat = merge_segments("hat", parts, length_m=supr + g.cerv_above_supr_m + g.head_length_m)
    names = ("pelvis", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l")
    segs = (full["pelvis"], hat, *(full[n] for n in names[1:]))
    return BodyParameters(segs, full.source + "; HAT merged by parallel-axis theorem", full.notes)


# ---------------------------------------------------------------------------------------------
# comparison
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class BSPDifference:
    """Differences for one segment, ours minus table (relative values are fractions).

    ``com_rel`` is |Δr'_G| / |r'_G,table| (NaN when the table COM is at the origin);
    ``inertia_rel`` has shape (3,) with NaN where the table gives no value.
    """

    name: str
    mass_ours_kg: float
    mass_table_kg: float
    mass_rel: float
    com_abs_m: float
    com_rel: float
    inertia_rel: np.ndarray

    @property
    def inertia_rel_max(self) -> float:
        """Largest |relative difference| over the given inertia axes (NaN if none given)."""
        finite = np.abs(self.inertia_rel[np.isfinite(self.inertia_rel)])
        return float(finite.max()) if finite.size else math.nan


def _argmax_abs(values: Sequence[float], names: Sequence[str]) -> tuple[float, str]:
    best, who = math.nan, ""
    for v, n in zip(values, names):
        if math.isfinite(v) and (math.isnan(best) or abs(v) > abs(best)):
            best, who = v, n
    return best, who


@dataclass(frozen=True, eq=False)
class BSPComparison:
    """Per-segment differences and their maxima (see :func:`compare_bsp`)."""

    rows: tuple[BSPDifference, ...]
    mass_sum_ours_kg: float
    mass_sum_table_kg: float

    def max_rel(self, quantity: Literal["mass", "com", "inertia"]) -> tuple[float, str]:
        """Largest |relative difference| of ``quantity`` and the segment where it occurs."""
        names = [r.name for r in self.rows]
        vals = {
            "mass": [r.mass_rel for r in self.rows],
            "com": [r.com_rel for r in self.rows],
            "inertia": [r.inertia_rel_max for r in self.rows],
        }
        if quantity not in vals:
            raise AnthropometryError(f"quantity must be 'mass', 'com' or 'inertia', got {quantity!r}")
        v, n = _argmax_abs(vals[quantity], names)
        return abs(v), n

    def as_rows(self) -> list[dict]:
        """One row per segment (mass in kg, COM distance in mm, differences in %) and a last row
        with the mass sums: the chapter's captioned table (:func:`gaitlib.book.results.table`)."""
        rows = [{"segment": r.name, "mass ours (kg)": r.mass_ours_kg, "mass table (kg)": r.mass_table_kg,
                 "Δm (%)": 100 * r.mass_rel, "ΔCOM (mm)": 1000 * r.com_abs_m, "max ΔI (%)": 100 * r.inertia_rel_max}
                for r in self.rows]
        rows.append({"segment": "sum", "mass ours (kg)": self.mass_sum_ours_kg,
                     "mass table (kg)": self.mass_sum_table_kg, "Δm (%)": "", "ΔCOM (mm)": "", "max ΔI (%)": ""})
        return rows

    def as_text(self, *, digits: int = 3) -> str:
        """The rows of :meth:`as_rows` as fixed-width text (for a printed, nbval-stable output)."""
        from gaitlib.core.formatting import format_table

        return format_table(self.as_rows(), digits=digits)


def compare_bsp(ours: BodyParameters, table: BodyParameters) -> BSPComparison:
    """Compare a BSP set with a reference table, segment by segment (ours − table).

    Every segment of ``table`` must exist in ``ours``.  Used for the chapter's side-by-side
    table against thesis Table 3.4.  Differences are expected: the thesis lengths are means
    over its capture; its masses sum to 74 kg; its lower-limb inertias correspond to the
    Vaughan regressions evaluated with A1 = 74 kg; its upper body follows Laananen et al.
    (1983), which we replace by Winter (1990) / de Leva (1996).

    Parameters
    ----------
    ours, table : BodyParameters

    Returns
    -------
    BSPComparison
        ``rows`` in table order; :meth:`BSPComparison.max_rel` gives the maxima.

    Raises
    ------
    UnknownSegmentError
        If a table segment is missing from ``ours``.
    """
    rows = []
    for t in table:
        o = ours[t.name]
        dcom = float(np.linalg.norm(o.com_local_m - t.com_local_m))
        ncom = float(np.linalg.norm(t.com_local_m))
        ti = t.inertia_principal_kgm2
        irel = np.full(3, math.nan)
        given = np.isfinite(ti) & (ti > 0)
        irel[given] = (o.inertia_principal_kgm2[given] - ti[given]) / ti[given]
        rows.append(
            BSPDifference(
                t.name, o.mass_kg, t.mass_kg, (o.mass_kg - t.mass_kg) / t.mass_kg,
                dcom, dcom / ncom if ncom > 0 else math.nan, irel,
            )
        )  # fmt: skip
    return BSPComparison(tuple(rows), ours.total_mass_kg, table.total_mass_kg)
