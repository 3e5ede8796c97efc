"""Pinocchio models of the body: topology as data, one generic builder.

Conventions are those of :mod:`gaitlib` (lab X forward, Y left, Z up; SI units; side
suffixes ``_r``/``_l``; absolute angles ``S = Sγ·Sβ·Sα``).  Segment frames follow the thesis
(Section 3.2, Fig. 3.5): origin at the segment's proximal joint, axes parallel to the lab axes
in the reference posture (upright, arms hanging, feet under the hips).  Every joint placement
therefore has an identity rotation and the reference posture is ``pin.neutral(model)``.

A model is described by a :class:`ModelSpec` (segments with parent, joint type, offset of the
joint in the parent frame, :class:`~gaitlib.body.anthropometry.SegmentBSP` and named points) and
built by :func:`build_model`, which only calls ``addJoint``, ``addJointFrame``,
``appendBodyToJoint(pin.Inertia(...))``, ``addBodyFrame`` and ``addFrame``.  Named points are
``OP_FRAME``s: joint centres ``J_<joint>`` (e.g. ``J_hip_r``), centres of mass
``COM_<segment>``, extreme points ``E_<name>`` (``E_head``, ``E_hand_r``, ``E_toe_r``,
``E_heel_r``) and markers ``M_<label>`` (e.g. ``M_RASIS``, supplied by the marker set).

Models (all with native joints; no massless virtual links)

==========================  ========  ==========================================  =====
function                    segments  joints                                      nv
==========================  ========  ==========================================  =====
build_thesis_3d_model       18        free-flyer at J1 + 17 spherical (Table 3.1)  57
build_trial_model           8         free-flyer at the lumbar joint + 7 sph.     27
build_thesis_2d_model       14        PX·PZ·RY composite root + 13 RY (Fig. 3.6)   16
build_trial_2d_model        7         PX·PZ·RY composite root + 6 RY              9
==========================  ========  ==========================================  =====

"Number of bodies": Pinocchio counts the universe as body 0, so ``model.nbodies`` (=
``model.njoints``) is 19 for the 18-segment thesis model; the thesis's "18 bodies" are the 18
moving joints ``model.njoints - 1`` = the 18 ``BODY`` frames.

Sagittal root: ``JointModelPlanar`` moves in the joint's XY plane; a planar joint in the lab XZ
plane would need a rotated joint frame and a compensating rotation in every child.  We use a
``JointModelComposite`` of ``PX``, ``PZ`` and ``RY`` instead: ``q_root = [x, z, β]`` directly
in lab axes, 3 DOF.

References
----------
Carpentier, J. et al. (2019). The Pinocchio C++ library. IEEE/SICE SII.
Thesis Sections 3.1–3.2, Eqs. (3.18)–(3.19), (3.92)–(3.93), Appendix A–B.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
import pinocchio as pin

from gaitlib.body import natural as _nat
from gaitlib.body.anthropometry import (
    BodyParameters,
    SegmentBSP,
    ThesisGeometry,
    TrialGeometry,
    UnknownSegmentError,
    segment_axis,
    thesis_geometry,
)
from gaitlib.body.natural import PlanarSegment, PlanarTreeSpec
from gaitlib.core.errors import GaitlibError
from gaitlib.core.rotations import rotation_from_angles

__all__ = [
    "ModelSpecError",
    "JointType",
    "PointSpec",
    "SegmentSpec",
    "ModelSpec",
    "THESIS_JOINT_NUMBERS",
    "build_model",
    "thesis_3d_spec",
    "build_thesis_3d_model",
    "trial_spec",
    "build_trial_model",
    "thesis_2d_spec",
    "build_thesis_2d_model",
    "trial_2d_spec",
    "build_trial_2d_model",
    "reference_configuration",
    "configuration_from_absolute_angles",
    "PlanarEquivalent",
    "planar_equivalent",
    "SmoothMotion",
    "FormulationAgreement",
    "formulation_agreement",
    "element_kinetic_energies",
]


class ModelSpecError(GaitlibError, ValueError):
    """An inconsistent model specification (unknown parent, duplicate name, bad root, …)."""


class JointType(Enum):
    """Native Pinocchio joints used by the body models."""

    FREE_FLYER = "free_flyer"  #: JointModelFreeFlyer, nq = 7, nv = 6
    SPHERICAL = "spherical"  #: JointModelSpherical, nq = 4, nv = 3
    REVOLUTE_Y = "revolute_y"  #: JointModelRY (about lab Y in the reference posture), nv = 1
    PLANAR_XZ = "planar_xz"  #: JointModelComposite(PX, PZ, RY), nv = 3

    @property
    def nv(self) -> int:
        """Number of velocity DOF."""
        return {"free_flyer": 6, "spherical": 3, "revolute_y": 1, "planar_xz": 3}[self.value]

    def joint_model(self) -> pin.JointModel:
        """A fresh Pinocchio joint model."""
        if self is JointType.FREE_FLYER:
            return pin.JointModelFreeFlyer()
        if self is JointType.SPHERICAL:
            return pin.JointModelSpherical()
        if self is JointType.REVOLUTE_Y:
            return pin.JointModelRY()
        jm = pin.JointModelComposite()
        jm.addJoint(pin.JointModelPX())
        jm.addJoint(pin.JointModelPZ())
        jm.addJoint(pin.JointModelRY())
        return jm


_ROOT_JOINTS = (JointType.FREE_FLYER, JointType.PLANAR_XZ)


def _vec3(value: object, what: str) -> np.ndarray:
    arr = np.array(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ModelSpecError(f"{what} must be a finite 3-vector, got {value!r}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PointSpec:
    """A named point fixed to a segment (becomes an ``OP_FRAME``).

    Attributes
    ----------
    name : str
        Stable frame name, e.g. ``"J_hip_r"``, ``"COM_thigh_r"``, ``"M_RASIS"``.
    position_local_m : ndarray, shape (3,)
        Position in the segment frame [m].
    """

    name: str
    position_local_m: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_local_m", _vec3(self.position_local_m, f"point {self.name!r}"))


@dataclass(frozen=True, eq=False)
class SegmentSpec:
    """One rigid segment of the tree.

    Attributes
    ----------
    name : str
        Segment (and ``BODY`` frame) name, e.g. ``"thigh_r"``.
    parent : str or None
        Parent segment; ``None`` for the root.
    joint : JointType
        Joint connecting the segment to its parent (root: to the lab).
    joint_name : str
        Pinocchio joint name, e.g. ``"hip_r"`` (the root's is ``"root"``).
    offset_in_parent_m : ndarray, shape (3,)
        Joint centre in the parent segment frame [m] (the segment's frame origin).
    bsp : SegmentBSP
        Mass, COM and principal inertia in this segment's frame.
    points : tuple of PointSpec
    """

    name: str
    parent: str | None
    joint: JointType
    joint_name: str
    offset_in_parent_m: np.ndarray
    bsp: SegmentBSP
    points: tuple[PointSpec, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "offset_in_parent_m", _vec3(self.offset_in_parent_m, f"offset of {self.name!r}"))
        if np.any(np.isnan(self.bsp.inertia_principal_kgm2)):
            raise ModelSpecError(f"segment {self.name!r}: BSP {self.bsp.name!r} has unknown (NaN) inertia")


@dataclass(frozen=True, eq=False)
class ModelSpec:
    """A kinematic tree: root first, every parent before its children.

    Attributes
    ----------
    name : str
    segments : tuple of SegmentSpec
    """

    name: str
    segments: tuple[SegmentSpec, ...]

    def __post_init__(self) -> None:
        if not self.segments:
            raise ModelSpecError(f"model {self.name!r} has no segments")
        root = self.segments[0]
        if root.parent is not None or root.joint not in _ROOT_JOINTS:
            raise ModelSpecError(
                f"model {self.name!r}: first segment {root.name!r} must be the root (parent None, "
                f"free-flyer or planar joint), got parent={root.parent!r}, joint={root.joint}"
            )
        seen: set[str] = set()
        joints: set[str] = set()
        points: set[str] = set()
        for s in self.segments:
            if s.name in seen:
                raise ModelSpecError(f"model {self.name!r}: duplicate segment {s.name!r}")
            if s is not root:
                if s.parent is None:
                    raise ModelSpecError(f"model {self.name!r}: second root {s.name!r}")
                if s.parent not in seen:
                    raise ModelSpecError(
                        f"model {self.name!r}: parent {s.parent!r} of {s.name!r} is unknown or listed after it"
                    )
                if s.joint in _ROOT_JOINTS:
                    raise ModelSpecError(f"model {self.name!r}: {s.name!r} has a root joint type {s.joint}")
            if s.joint_name in joints:
                raise ModelSpecError(f"model {self.name!r}: duplicate joint name {s.joint_name!r}")
            for p in s.points:
                if p.name in points or p.name in seen | {s.name}:
                    raise ModelSpecError(f"model {self.name!r}: duplicate frame name {p.name!r}")
                points.add(p.name)
            seen.add(s.name)
            joints.add(s.joint_name)

    def __getitem__(self, name: str) -> SegmentSpec:
        for s in self.segments:
            if s.name == name:
                return s
        raise UnknownSegmentError(f"model {self.name!r} has no segment {name!r}; segments: {[s.name for s in self.segments]}")

    @property
    def nv(self) -> int:
        """Total number of velocity DOF."""
        return sum(s.joint.nv for s in self.segments)

    @property
    def total_mass_kg(self) -> float:
        """Sum of the segment masses [kg]."""
        return float(sum(s.bsp.mass_kg for s in self.segments))

    def with_points(self, points: Mapping[str, tuple[str, Sequence[float] | np.ndarray]]) -> ModelSpec:
        """Copy with extra named points (e.g. markers), ``{name: (segment, position (3,))}``."""
        extra: dict[str, list[PointSpec]] = {}
        names = {s.name for s in self.segments}
        for pname, (seg, pos) in points.items():
            if seg not in names:
                raise UnknownSegmentError(f"point {pname!r}: model {self.name!r} has no segment {seg!r}")
            extra.setdefault(seg, []).append(PointSpec(pname, np.asarray(pos, dtype=float)))
        segs = tuple(replace(s, points=s.points + tuple(extra.get(s.name, ()))) for s in self.segments)
        return ModelSpec(self.name, segs)


def build_model(spec: ModelSpec) -> pin.Model:
    """Build the Pinocchio model of a :class:`ModelSpec` (the only builder).

    For each segment, in order: ``addJoint`` (placement = offset, identity rotation),
    ``addJointFrame``, ``appendBodyToJoint(pin.Inertia(m, c, diag(I)))``, ``addBodyFrame``
    (named after the segment) and one ``OP_FRAME`` per named point.

    Parameters
    ----------
    spec : ModelSpec

    Returns
    -------
    pin.Model
        Gravity ``(0, 0, −9.81) m/s²`` (Pinocchio default); joint order = ``spec.segments``.
    """
    model = pin.Model()
    model.name = spec.name
    joint_ids: dict[str, int] = {}
    for s in spec.segments:
        parent = 0 if s.parent is None else joint_ids[s.parent]
        jid = model.addJoint(parent, s.joint.joint_model(), pin.SE3(np.eye(3), s.offset_in_parent_m), s.joint_name)
        jframe = model.addJointFrame(jid, -1)
        b = s.bsp
        model.appendBodyToJoint(
            jid, pin.Inertia(b.mass_kg, np.array(b.com_local_m), np.diag(b.inertia_principal_kgm2)), pin.SE3.Identity()
        )
        bframe = model.addBodyFrame(s.name, jid, pin.SE3.Identity(), jframe)
        for p in s.points:
            placement = pin.SE3(np.eye(3), np.array(p.position_local_m))
            model.addFrame(pin.Frame(p.name, jid, bframe, placement, pin.FrameType.OP_FRAME))
        joint_ids[s.name] = jid
    return model


# ---------------------------------------------------------------------------------------------
# topologies
# ---------------------------------------------------------------------------------------------

#: Thesis joint numbering (Fig. 3.5(b), Appendix A) → our joint names.
THESIS_JOINT_NUMBERS: Mapping[str, str] = {
    "J1": "lumbar", "J2": "hip_r", "J3": "hip_l", "J4": "cervical", "J5": "shoulder_r",
    "J6": "shoulder_l", "J7": "atlanto", "J8": "elbow_r", "J9": "wrist_r", "J10": "elbow_l",
    "J11": "wrist_l", "J12": "knee_r", "J13": "ankle_r", "J14": "mtp_r", "J15": "knee_l",
    "J16": "ankle_l", "J17": "mtp_l",
}  # fmt: skip


def _segment(
    bsp: SegmentBSP,
    parent: str | None,
    joint: JointType,
    joint_name: str,
    offset: Sequence[float] | np.ndarray,
    *points: tuple[str, Sequence[float] | np.ndarray],
    joint_centre: str | None = None,
) -> SegmentSpec:
    pts = [PointSpec(f"COM_{bsp.name}", np.array(bsp.com_local_m))]
    if joint_centre:
        pts.insert(0, PointSpec(joint_centre, np.zeros(3)))
    pts += [PointSpec(n, np.asarray(p, dtype=float)) for n, p in points]
    return SegmentSpec(bsp.name, parent, joint, joint_name, np.asarray(offset, dtype=float), bsp, tuple(pts))


def _length(bsp: BodyParameters, name: str, fallback: float | None = None) -> float:
    L = bsp[name].length_m
    if math.isnan(L):
        if fallback is None:
            raise ModelSpecError(f"segment {name!r} has no length in BSP set {bsp.source!r}")
        return fallback
    return L


def thesis_3d_spec(bsp: BodyParameters, *, geometry: ThesisGeometry | None = None) -> ModelSpec:
    """Topology of the thesis 3D model (Section 3.1.1, Table 3.1, Fig. 3.5).

    18 segments; free-flyer root on the pelvis at the lumbar joint J1 (the thesis's driver
    point, Eq. 3.25) and 17 spherical joints J1…J17 (:data:`THESIS_JOINT_NUMBERS`; the torso
    joins the pelvis at J1).  Offsets come from the BSP segment lengths and ``geometry``
    (pelvis hip offsets of Table A.1, shoulder placement, hindfoot inclination).

    Parameters
    ----------
    bsp : BodyParameters
        The 18 thesis segments (e.g. :func:`~gaitlib.body.anthropometry.bsp_thesis_3d` or
        :func:`~gaitlib.body.anthropometry.thesis_table_3_4`; NaN pelvis/torso lengths are taken
        from ``geometry``).
    geometry : ThesisGeometry, optional
        Default :func:`~gaitlib.body.anthropometry.thesis_geometry`.

    Returns
    -------
    ModelSpec
    """
    g = geometry or thesis_geometry()
    drop = _length(bsp, "pelvis", g.pelvis_drop_m)
    torso = _length(bsp, "torso", g.torso_length_m)
    FF, SPH = JointType.FREE_FLYER, JointType.SPHERICAL
    segs = [
        _segment(bsp["pelvis"], None, FF, "root", (0, 0, 0), joint_centre="J_lumbar"),
        _segment(bsp["torso"], "pelvis", SPH, "lumbar", (0, 0, 0)),
        _segment(bsp["neck"], "torso", SPH, "cervical", (0, 0, torso), joint_centre="J_cervical"),
        _segment(bsp["head"], "neck", SPH, "atlanto", (0, 0, _length(bsp, "neck")),
                 ("E_head", (0, 0, _length(bsp, "head"))), joint_centre="J_atlanto"),
    ]  # fmt: skip
    for side, sign in (("r", -1.0), ("l", 1.0)):
        arm, fore, hand = (f"{k}_{side}" for k in ("arm", "forearm", "hand"))
        segs += [
            _segment(bsp[arm], "torso", SPH, f"shoulder_{side}", (0, sign * g.shoulder_half_width_m, torso - g.shoulder_drop_m),
                     joint_centre=f"J_shoulder_{side}"),
            _segment(bsp[fore], arm, SPH, f"elbow_{side}", (0, 0, -_length(bsp, arm)), joint_centre=f"J_elbow_{side}"),
            _segment(bsp[hand], fore, SPH, f"wrist_{side}", (0, 0, -_length(bsp, fore)),
                     (f"E_hand_{side}", (0, 0, -_length(bsp, hand))), joint_centre=f"J_wrist_{side}"),
        ]  # fmt: skip
    for side, sign in (("r", -1.0), ("l", 1.0)):
        thigh, shank, hf, ff = (f"{k}_{side}" for k in ("thigh", "shank", "hindfoot", "forefoot"))
        L_hf = _length(bsp, hf)
        segs += [
            _segment(bsp[thigh], "pelvis", SPH, f"hip_{side}", (g.hip_forward_m, sign * g.hip_half_width_m, -drop),
                     joint_centre=f"J_hip_{side}"),
            _segment(bsp[shank], thigh, SPH, f"knee_{side}", (0, 0, -_length(bsp, thigh)), joint_centre=f"J_knee_{side}"),
            _segment(bsp[hf], shank, SPH, f"ankle_{side}", (0, 0, -_length(bsp, shank)), joint_centre=f"J_ankle_{side}"),
            _segment(bsp[ff], hf, SPH, f"mtp_{side}", L_hf * g.hindfoot_axis(L_hf),
                     (f"E_toe_{side}", _length(bsp, ff) * segment_axis(ff)), joint_centre=f"J_mtp_{side}"),
        ]  # fmt: skip
    # thesis Table 3.1 order
    order = ("pelvis", "torso", "neck", "head", "arm_r", "forearm_r", "hand_r", "arm_l", "forearm_l", "hand_l",
             "thigh_r", "shank_r", "hindfoot_r", "forefoot_r", "thigh_l", "shank_l", "hindfoot_l", "forefoot_l")  # fmt: skip
    by_name = {s.name: s for s in segs}
    return ModelSpec("thesis_3d", tuple(by_name[n] for n in order))


def build_thesis_3d_model(
    bsp: BodyParameters,
    *,
    geometry: ThesisGeometry | None = None,
    markers: Mapping[str, tuple[str, Sequence[float] | np.ndarray]] | None = None,
) -> pin.Model:
    """The 18-segment, 57-DOF thesis model (Section 3.1.1): ``build_model(thesis_3d_spec(...))``.

    Parameters
    ----------
    bsp : BodyParameters
        See :func:`thesis_3d_spec`.
    geometry : ThesisGeometry, optional
    markers : mapping, optional
        ``{"M_RASIS": ("pelvis", (x, y, z)), ...}`` added as ``OP_FRAME``s.

    Returns
    -------
    pin.Model
        ``nv == 57``, ``nq == 7 + 17·4 == 75``, ``njoints == 19`` (universe + 18).

    Examples
    --------
    >>> from gaitlib.body.anthropometry import bsp_thesis_3d
    >>> m = build_thesis_3d_model(bsp_thesis_3d())
    >>> m.nv, m.njoints - 1, round(float(pin.computeTotalMass(m)), 6)
    (57, 18, 85.0)
    """
    spec = thesis_3d_spec(bsp, geometry=geometry)
    return build_model(spec.with_points(markers) if markers else spec)


def trial_spec(bsp: BodyParameters, *, geometry: TrialGeometry) -> ModelSpec:
    """Topology of the reduced 3D trial model: pelvis, HAT, thighs, shanks, feet.

    Free-flyer root on the pelvis at the lumbar joint; spherical lumbar (HAT), hips, knees
    and ankles: 8 segments, ``nv = 6 + 7·3 = 27``.  (Lumping the pelvis into the HAT would
    give the 6-spherical, 24-DOF variant.)  Segment lengths come from ``bsp``; hip width,
    ankle height and heel offset from ``geometry``.

    Parameters
    ----------
    bsp : BodyParameters
        :func:`~gaitlib.body.anthropometry.bsp_trial` segments.
    geometry : TrialGeometry
    """
    FF, SPH = JointType.FREE_FLYER, JointType.SPHERICAL
    segs = [
        _segment(bsp["pelvis"], None, FF, "root", (0, 0, 0), joint_centre="J_lumbar"),
        _segment(bsp["hat"], "pelvis", SPH, "lumbar", (0, 0, 0), ("E_head", (0, 0, _length(bsp, "hat")))),
    ]
    drop = _length(bsp, "pelvis")
    for side, sign in (("r", -1.0), ("l", 1.0)):
        thigh, shank, foot = (f"{k}_{side}" for k in ("thigh", "shank", "foot"))
        heel = np.array([-geometry.heel_offset_m, 0.0, -geometry.ankle_height_m])
        segs += [
            _segment(bsp[thigh], "pelvis", SPH, f"hip_{side}", (0, sign * geometry.hip_half_width_m, -drop), joint_centre=f"J_hip_{side}"),
            _segment(bsp[shank], thigh, SPH, f"knee_{side}", (0, 0, -_length(bsp, thigh)), joint_centre=f"J_knee_{side}"),
            _segment(bsp[foot], shank, SPH, f"ankle_{side}", (0, 0, -_length(bsp, shank)),
                     (f"E_heel_{side}", heel), (f"E_toe_{side}", heel + [_length(bsp, foot), 0, 0]), joint_centre=f"J_ankle_{side}"),
        ]  # fmt: skip
    return ModelSpec("trial_3d", tuple(segs))


def build_trial_model(
    bsp: BodyParameters,
    *,
    geometry: TrialGeometry,
    markers: Mapping[str, tuple[str, Sequence[float] | np.ndarray]] | None = None,
) -> pin.Model:
    """Reduced 3D model of the real trial (HAT + pelvis + legs), ``nv == 27``.

    Parameters
    ----------
    bsp : BodyParameters
        :func:`~gaitlib.body.anthropometry.bsp_trial` (e.g. 55.33 kg, 1.720 m).
    geometry : TrialGeometry
        Segment lengths are parameters, to be fitted from markers.
    markers : mapping, optional
        ``{name: (segment, position (3,))}`` marker ``OP_FRAME``s.
    """
    spec = trial_spec(bsp, geometry=geometry)
    return build_model(spec.with_points(markers) if markers else spec)


def _planar_bsp(b: SegmentBSP) -> SegmentBSP:
    """Fill inertias a sagittal table does not give (NaN) with I_Y; they never act in 2D."""
    i = np.array(b.inertia_principal_kgm2)
    i[np.isnan(i)] = i[1]
    return SegmentBSP(b.name, b.mass_kg, b.length_m, b.com_local_m * [1.0, 0.0, 1.0], i)


def thesis_2d_spec(bsp2d: BodyParameters, *, geometry: ThesisGeometry | None = None) -> ModelSpec:
    """Topology of the thesis sagittal model (Section 3.1.2, Figs. 3.3 and 3.6).

    14 segments: trunk (pelvis+torso) with the ``PX·PZ·RY`` root at the hip-joint centre
    line, head (neck+head), arms and forearms (forearm+hand) at the top of the trunk (J4 —
    the 2D model has no separate shoulder point), thighs at the hip, shanks, hindfeet,
    forefeet; 13 revolute joints about Y: ``nv = 3 + 13 = 16``.

    Parameters
    ----------
    bsp2d : BodyParameters
        :func:`~gaitlib.body.anthropometry.bsp_2d_from_3d` or
        :func:`~gaitlib.body.anthropometry.thesis_table_3_5`.  NaN I_X/I_Z are set to I_Y and COMs
        are projected on the sagittal plane.
    geometry : ThesisGeometry, optional
        Hindfoot inclination (ankle and MTP heights).
    """
    g = geometry or thesis_geometry()
    b = {s.name: _planar_bsp(s) for s in bsp2d}
    if missing := {"trunk", "head", "arm_r", "forearm_r", "thigh_r"} - set(b):
        raise UnknownSegmentError(f"2D BSP set lacks segments {sorted(missing)}")
    RY = JointType.REVOLUTE_Y
    top = _length(bsp2d, "trunk")
    segs = [
        _segment(b["trunk"], None, JointType.PLANAR_XZ, "root", (0, 0, 0), ("J_cervical", (0, 0, top)), joint_centre="J_hip"),
        _segment(b["head"], "trunk", RY, "cervical", (0, 0, top), ("E_head", (0, 0, _length(bsp2d, "head")))),
    ]
    for side in "rl":
        arm, fore = f"arm_{side}", f"forearm_{side}"
        segs += [
            _segment(b[arm], "trunk", RY, f"shoulder_{side}", (0, 0, top)),
            _segment(b[fore], arm, RY, f"elbow_{side}", (0, 0, -_length(bsp2d, arm)),
                     (f"E_hand_{side}", (0, 0, -_length(bsp2d, fore))), joint_centre=f"J_elbow_{side}"),
        ]  # fmt: skip
    for side in "rl":
        thigh, shank, hf, ff = (f"{k}_{side}" for k in ("thigh", "shank", "hindfoot", "forefoot"))
        L_hf = _length(bsp2d, hf)
        segs += [
            _segment(b[thigh], "trunk", RY, f"hip_{side}", (0, 0, 0)),
            _segment(b[shank], thigh, RY, f"knee_{side}", (0, 0, -_length(bsp2d, thigh)), joint_centre=f"J_knee_{side}"),
            _segment(b[hf], shank, RY, f"ankle_{side}", (0, 0, -_length(bsp2d, shank)), joint_centre=f"J_ankle_{side}"),
            _segment(b[ff], hf, RY, f"mtp_{side}", L_hf * g.hindfoot_axis(L_hf),
                     (f"E_toe_{side}", (_length(bsp2d, ff), 0, 0)), joint_centre=f"J_mtp_{side}"),
        ]  # fmt: skip
    return ModelSpec("thesis_2d", tuple(segs))


def build_thesis_2d_model(bsp2d: BodyParameters, *, geometry: ThesisGeometry | None = None) -> pin.Model:
    """The 14-segment, 16-DOF thesis sagittal model: ``build_model(thesis_2d_spec(...))``.

    Examples
    --------
    >>> from gaitlib.body.anthropometry import thesis_table_3_5
    >>> build_thesis_2d_model(thesis_table_3_5()).nv
    16
    """
    return build_model(thesis_2d_spec(bsp2d, geometry=geometry))


def trial_2d_spec(bsp2d: BodyParameters, *, geometry: TrialGeometry) -> ModelSpec:
    """Reduced sagittal model of the trial: trunk (pelvis+HAT) + legs with one-segment feet.

    ``PX·PZ·RY`` root at the hip, 6 revolute joints: ``nv = 9``.

    Parameters
    ----------
    bsp2d : BodyParameters
        ``bsp_2d_from_3d(bsp_trial(...), rules=TRIAL_2D_RULES)``.
    geometry : TrialGeometry
        Ankle height and heel offset of the foot points.
    """
    b = {s.name: _planar_bsp(s) for s in bsp2d}
    RY = JointType.REVOLUTE_Y
    segs = [
        _segment(b["trunk"], None, JointType.PLANAR_XZ, "root", (0, 0, 0), ("E_head", (0, 0, _length(bsp2d, "trunk"))),
                 joint_centre="J_hip"),
    ]  # fmt: skip
    heel = np.array([-geometry.heel_offset_m, 0.0, -geometry.ankle_height_m])
    for side in "rl":
        thigh, shank, foot = (f"{k}_{side}" for k in ("thigh", "shank", "foot"))
        segs += [
            _segment(b[thigh], "trunk", RY, f"hip_{side}", (0, 0, 0)),
            _segment(b[shank], thigh, RY, f"knee_{side}", (0, 0, -_length(bsp2d, thigh)), joint_centre=f"J_knee_{side}"),
            _segment(b[foot], shank, RY, f"ankle_{side}", (0, 0, -_length(bsp2d, shank)),
                     (f"E_heel_{side}", heel), (f"E_toe_{side}", heel + [_length(bsp2d, foot), 0, 0]), joint_centre=f"J_ankle_{side}"),
        ]  # fmt: skip
    return ModelSpec("trial_2d", tuple(segs))


def build_trial_2d_model(bsp2d: BodyParameters, *, geometry: TrialGeometry) -> pin.Model:
    """Reduced sagittal trial model (``nv == 9``): ``build_model(trial_2d_spec(...))``."""
    return build_model(trial_2d_spec(bsp2d, geometry=geometry))


# ---------------------------------------------------------------------------------------------
# configurations
# ---------------------------------------------------------------------------------------------


def _root_kind(model: pin.Model) -> JointType:
    nq = model.joints[1].nq if model.njoints > 1 else 0
    if nq == 7:
        return JointType.FREE_FLYER
    if nq == 3 and model.joints[1].nv == 3:
        return JointType.PLANAR_XZ
    raise ModelSpecError(f"model {model.name!r}: root joint is neither free-flyer nor PX·PZ·RY composite")


def reference_configuration(model: pin.Model, *, root_position_m: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Configuration of the reference posture (all segment frames lab-aligned), shape (nq,).

    Parameters
    ----------
    model : pin.Model
        A model from this module (free-flyer or ``PX·PZ·RY`` root).
    root_position_m : array_like, shape (3,)
        Root joint position in the lab [m]; a sagittal model uses its x and z.
    """
    q = pin.neutral(model)
    p = _vec3(root_position_m, "root_position_m")
    if _root_kind(model) is JointType.FREE_FLYER:
        q[:3] = p
    else:
        q[0], q[1] = p[0], p[2]
    return q


def configuration_from_absolute_angles(
    model: pin.Model,
    root_position_m: Sequence[float] | np.ndarray,
    angles_rad: np.ndarray,
) -> np.ndarray:
    """Pinocchio ``q`` from the thesis independent coordinates (Appendix B, vector z).

    The thesis drives the position of the root point (J1) and the absolute angles
    (α_i, β_i, γ_i) of every segment (Eqs. 3.18 and 3.24–3.25).  Because all joint
    placements here have identity rotation, a child's relative rotation is
    ``S_parentᵀ · S_child``.

    Parameters
    ----------
    model : pin.Model
        Built by this module (free-flyer + spherical, or ``PX·PZ·RY`` + ``RY``).
    root_position_m : array_like, shape (3,)
        Root joint position [m].
    angles_rad : ndarray, shape (njoints − 1, 3)
        Absolute (α, β, γ) of each segment in joint order [rad].  For revolute-Y joints only
        β is used (α = γ = 0 is required).

    Returns
    -------
    ndarray, shape (nq,)
    """
    angles = np.asarray(angles_rad, dtype=float)
    n = model.njoints - 1
    if angles.shape != (n, 3):
        raise ModelSpecError(f"angles_rad must have shape ({n}, 3) for model {model.name!r}, got {angles.shape}")
    R = [np.eye(3)] + [rotation_from_angles(*a) for a in angles]
    q = pin.neutral(model)
    p = _vec3(root_position_m, "root_position_m")
    for j in range(1, model.njoints):
        jm = model.joints[j]
        iq = jm.idx_q
        R_rel = R[model.parents[j]].T @ R[j]
        if jm.nq == 7:
            q[iq : iq + 3] = p
            q[iq + 3 : iq + 7] = pin.Quaternion(R_rel).coeffs()
        elif jm.nq == 4:
            q[iq : iq + 4] = pin.Quaternion(R_rel).coeffs()
        elif jm.nq == 3:
            q[iq : iq + 3] = (p[0], p[2], math.atan2(R_rel[0, 2], R_rel[0, 0]))
        elif jm.nq == 1:
            if abs(angles[j - 1, 0]) > 1e-12 or abs(angles[j - 1, 2]) > 1e-12:
                raise ModelSpecError(f"joint {model.names[j]!r} is revolute about Y: α and γ must be 0")
            q[iq] = math.atan2(R_rel[0, 2], R_rel[0, 0])
        else:  # pragma: no cover - not produced by this module
            raise ModelSpecError(f"joint {model.names[j]!r} of type {jm.shortname()} is not supported")
    return q


# ---------------------------------------------------------------------------------------------
# absolute angles (thesis Eqs. 3.18-3.19, 3.92-3.93)
# ---------------------------------------------------------------------------------------------


# ---------------------------------------------------------------------------------------------
# the same sagittal model in natural coordinates
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanarEquivalent:
    """A sagittal Pinocchio model re-expressed as a natural-coordinates tree.

    Attributes
    ----------
    spec : PlanarTreeSpec
        Same segments (joint order), masses, COMs and I_Y as the Pinocchio model.
    driver_offset_rad : ndarray, shape (nv,)
        ``z_natural = q_pinocchio + driver_offset_rad``: zero for the root x, z; for every
        segment the reference-posture angle of its natural axis ``x'`` (root) or its change
        from the parent's (children).  Velocities and accelerations are equal.
    """

    spec: PlanarTreeSpec
    driver_offset_rad: np.ndarray

    def drivers(self, q: np.ndarray) -> np.ndarray:
        """Natural driver values ``z`` (nv,) of a Pinocchio configuration ``q`` (nq = nv,)."""
        return np.asarray(q, dtype=float) + self.driver_offset_rad


def planar_equivalent(model: pin.Model, *, tol_m: float = 1e-9) -> PlanarEquivalent:
    """Natural-coordinates tree (:mod:`gaitlib.body.natural`) of a sagittal model of this module.

    Each body becomes a :class:`~gaitlib.body.natural.PlanarSegment` whose proximal point is its
    joint and whose distal point is its first child joint away from the origin (else its
    ``E_*`` extreme point, e.g. ``E_toe_r``); further child joints become extra points.  The
    natural axis ``x'`` then points from joint to distal point and the COM is re-expressed
    as ``(along, perp)``.  Natural torques are Pinocchio's ``rnea`` torques of the same model
    (module docstring of :mod:`gaitlib.body.natural`), which the chapter and
    ``tests/test_model.py`` check.

    Parameters
    ----------
    model : pin.Model
        ``PX·PZ·RY`` root and revolute-Y joints with identity placement rotations
        (:func:`build_thesis_2d_model`, :func:`build_trial_2d_model`).
    tol_m : float
        Distance under which two child joints are the same point [m].

    Returns
    -------
    PlanarEquivalent

    Raises
    ------
    ModelSpecError
        If the model is not sagittal, or a leaf body has no ``E_*`` point to define its axis.
    """
    if _root_kind(model) is not JointType.PLANAR_XZ or model.nq != model.nv:
        raise ModelSpecError(f"model {model.name!r} is not a sagittal PX·PZ·RY + RY model")
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(2, model.njoints):
        if model.joints[j].shortname() != "JointModelRY":
            raise ModelSpecError(f"joint {model.names[j]!r} of model {model.name!r} is not revolute about Y")
        children[model.parents[j]].append(j)
    extremes: dict[int, list[tuple[str, np.ndarray]]] = {j: [] for j in range(model.njoints)}
    body = {f.parentJoint: f.name for f in model.frames if f.type == pin.FrameType.BODY}
    for f in model.frames:
        if f.type == pin.FrameType.OP_FRAME and f.name.startswith("E_"):
            extremes[f.parentJoint].append((f.name, f.placement.translation.copy()))

    segs: list[PlanarSegment] = []
    point_of: dict[int, dict[str, np.ndarray]] = {}  # joint -> {point name: body-frame position}
    theta0 = np.zeros(model.njoints)
    for j in range(1, model.njoints):
        name = body.get(j, model.names[j])
        parent = model.parents[j]
        if parent == 0:
            proximal = "root"
        else:
            here = model.jointPlacements[j].translation
            proximal = next(n for n, p in point_of[parent].items() if np.linalg.norm(p - here) < tol_m)
        pts: dict[str, np.ndarray] = {}
        for c in children[j]:
            p = model.jointPlacements[c].translation.copy()
            if np.linalg.norm(p) < tol_m or any(np.linalg.norm(p - o) < tol_m for o in pts.values()):
                continue
            pts[f"P_{model.names[c]}"] = p
        if not pts:
            if not extremes[j]:
                raise ModelSpecError(f"body {name!r} of model {model.name!r} has no child joint and no E_* point")
            n, p = extremes[j][0]
            pts[n] = p
        distal, d = next(iter(pts.items()))
        length = float(np.hypot(d[0], d[2]))
        ex = np.array([d[0], d[2]]) / length  # x' in the body (X, Z) plane
        ez = np.array([-ex[1], ex[0]])  # x' × Y
        theta0[j] = math.atan2(-ex[1], ex[0])

        def local(p: np.ndarray) -> tuple[float, float]:
            v = np.array([p[0], p[2]])
            return float(v @ ex), float(v @ ez)

        inertia = model.inertias[j]
        extra = tuple((n, *local(p)) for n, p in list(pts.items())[1:])
        segs.append(
            PlanarSegment(name, parent - 1, proximal, distal, length, float(inertia.mass),
                          local(inertia.lever), float(inertia.inertia[1, 1]), extra)
        )  # fmt: skip
        point_of[j] = {proximal: np.zeros(3), **pts}
    offset = np.zeros(model.nv)
    offset[2] = theta0[1]
    for j in range(2, model.njoints):
        offset[model.joints[j].idx_v] = theta0[j] - theta0[model.parents[j]]
    return PlanarEquivalent(PlanarTreeSpec(tuple(segs), name=model.name), offset)


@dataclass(frozen=True)
class SmoothMotion:
    """Analytic motion ``q(t) = q0 + Σ_h A_h sin(ω_h t + ψ_h)`` per coordinate, with exact
    derivatives (a synthetic motion for checks, not gait).

    Build with :meth:`random`; calling it gives ``(q, q̇, q̈)`` at ``t`` [s], each (nv,).
    """

    offset: np.ndarray  # (nv,)
    amplitude: np.ndarray  # (nv, H)
    omega_rad_s: np.ndarray  # (nv, H)
    phase_rad: np.ndarray  # (nv, H)

    @classmethod
    def random(cls, q0: np.ndarray, scale: np.ndarray | Sequence[float], *, seed: int, harmonics: int = 3) -> SmoothMotion:
        """Random amplitudes (≤ ``scale``), frequencies 2–12 rad/s and phases, seeded."""
        rng = np.random.default_rng(seed)
        n = len(q0)
        amp = np.asarray(scale, dtype=float)[:, None] * rng.uniform(0.3, 1.0, (n, harmonics)) / harmonics
        return cls(np.asarray(q0, dtype=float), amp, rng.uniform(2.0, 12.0, (n, harmonics)),
                   rng.uniform(0.0, 2 * np.pi, (n, harmonics)))  # fmt: skip

    def __call__(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        arg = self.omega_rad_s * t_s + self.phase_rad
        a, w = self.amplitude, self.omega_rad_s
        return (self.offset + (a * np.sin(arg)).sum(1), (a * w * np.cos(arg)).sum(1),
                -(a * w**2 * np.sin(arg)).sum(1))  # fmt: skip


@dataclass(frozen=True)
class FormulationAgreement:
    """Inverse dynamics of one sagittal model by the two formulations on the same motion.

    Attributes
    ----------
    t_s : ndarray, shape (n_frames,)
    natural, pinocchio : ndarray, shape (n_frames, nv)
        ``[F_x, F_z, M_y, τ_1, …]`` (N, N·m) from natural coordinates (Eq. 3.54) and
        ``pin.rnea``.
    names : tuple of str
        Coordinate names (``root x``, ``root z``, ``root β``, then the joints).
    max_rel : float
        ``max_k max_t |natural − pinocchio| / max_t |pinocchio|`` over the coordinates k.
    """

    t_s: np.ndarray
    natural: np.ndarray
    pinocchio: np.ndarray
    names: tuple[str, ...]
    max_rel: float


def formulation_agreement(model: pin.Model, motion: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
                          t_s: np.ndarray) -> FormulationAgreement:
    """Natural-coordinates IDA (:mod:`gaitlib.body.natural`) against Pinocchio RNEA on one motion.

    Parameters
    ----------
    model : pin.Model
        A sagittal model (:func:`build_thesis_2d_model`, :func:`build_trial_2d_model`).
    motion : callable
        ``motion(t) -> (q, q̇, q̈)`` in Pinocchio coordinates, e.g. :class:`SmoothMotion`.
    t_s : ndarray, shape (n_frames,)

    Returns
    -------
    FormulationAgreement
    """
    eq = planar_equivalent(model)
    nm = _nat.build_natural_model(eq.spec)
    t = np.asarray(t_s, dtype=float)

    def drivers(s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, v, a = motion(s)
        return eq.drivers(q), v, a

    traj = _nat.inverse_dynamics_trajectory(nm, drivers, t)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, *motion(float(s))) for s in t])
    scale = np.abs(tau).max(axis=0)
    rel = float((np.abs(traj.generalized - tau).max(axis=0) / np.where(scale > 0, scale, 1.0)).max())
    names = ("root x", "root z", "root β", *(model.names[j] for j in range(2, model.njoints)))
    return FormulationAgreement(t, traj.generalized, tau, names, rel)


def element_kinetic_energies(segment: SegmentBSP, *, n_samples: int, seed: int,
                             distal_local_m: np.ndarray | None = None) -> np.ndarray:
    """Kinetic energy of one segment by the natural-coordinates element mass matrix (Eq. 3.48)
    and by ``pin.Inertia`` for random poses and velocities.

    The element is the segment's proximal point (origin), its distal point at
    ``length · segment_axis`` and the unit vectors ``u`` = the first lab axis not along the
    segment, ``v`` = Y (thesis Fig. 3.10); the inertia is the segment's principal tensor.

    Parameters
    ----------
    segment : SegmentBSP
    n_samples : int
    seed : int
        Seed of ``np.random.default_rng``.
    distal_local_m : ndarray, shape (3,), optional
        Distal point in the segment frame; needed where :func:`segment_axis` has no axis
        (hindfeet).

    Returns
    -------
    ndarray, shape (n_samples, 2)
        ``[½ q̇ᵀ M_e q̇, ½ νᵀ I ν]`` [J].
    """
    rng = np.random.default_rng(seed)
    rj = segment.length_m * segment_axis(segment.name) if distal_local_m is None else np.asarray(distal_local_m, float)
    axis = rj / np.linalg.norm(rj)
    u = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.5 else np.array([0.0, 0.0, 1.0])
    v = np.array([0.0, 1.0, 0.0])
    m_e = _nat.element_mass_matrix_3d(segment.mass_kg, segment.com_local_m, segment.inertia_principal_kgm2,
                                      distal_local_m=rj, u_local=u, v_local=v)
    inertia = pin.Inertia(segment.mass_kg, np.array(segment.com_local_m), np.diag(segment.inertia_principal_kgm2))
    out = np.empty((n_samples, 2))
    for k in range(n_samples):
        R = pin.exp3(rng.normal(size=3))
        v_i, omega = rng.normal(size=3), 3.0 * rng.normal(size=3)
        qd = np.concatenate([v_i, v_i + np.cross(omega, R @ rj), np.cross(omega, R @ u), np.cross(omega, R @ v)])
        out[k] = 0.5 * qd @ m_e @ qd, 0.5 * inertia.vtiv(pin.Motion(R.T @ v_i, R.T @ omega))
    return out
