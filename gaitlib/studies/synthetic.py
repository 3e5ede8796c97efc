"""Synthetic trials of known answer: a protocol's model driven by a smooth motion, written as C3D.

Used to check that ``gaitlib ida`` recovers joint torques it did not see (thesis Chapter 4
chain end to end, on any protocol):

1. **Subject.** A marker cloud at one instant (e.g. one frame of a real trial of the
   protocol) is put through the protocol's rules; the generic builder of
   :mod:`gaitlib.body.subject` turns the resulting joint centres and axes into the *truth* model
   (geometry of that instant, de Leva BSP). Every marker is fixed in its carrier body. Since
   the rules are rigid-body invariant, evaluating them on the moved markers gives exactly the
   truth model's joint centres and axes at every frame.
2. **Motion.** The thesis's independent coordinates z (root position + absolute angles,
   Section 4.3.2) of the reference posture plus a forward walk and seeded sums of sines:
   (q, v, a) follow exactly from z, ż, z̈ (:func:`gaitlib.motion.coordinates.state_from_independent`).
3. **Ground reactions.** The total external wrench G̃ the motion needs (RNEA root entries,
   Eq. 4.6) is split between the feet by a known smooth law: all on the stance foot in
   single support, a linear hand-over in double support. Each foot stands on its own C3D
   type-2 plate, 1000 Hz, written as the plate measures it (force and moment *on the plate*,
   plate axes with z into the plate, moments about the sensor origin, which lies
   ``origin_depth_m`` below the surface; C3D ``ORIGIN`` = vector from the sensor origin to the
   surface centre in plate axes).
4. **Truth torques** are :func:`gaitlib.kinetics.inverse_dynamics.joint_torques` of the truth model with those
   foot wrenches.

Units SI inside; the C3D stores mm, N and N·mm as a lab would.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.interpolate import make_interp_spline

from gaitlib.motion.coordinates import independent_coordinates, state_from_independent
from gaitlib.motion.coordinates import Motion
from gaitlib.kinetics.inverse_dynamics import inverse_dynamics, joint_torques
from gaitlib.protocols.joint_centres import joint_centres
from gaitlib.body.model import SmoothMotion
from gaitlib.protocols.protocol import Protocol, load_protocol
from gaitlib.kinetics.wrench import Wrench
from gaitlib.body.subject import bsp_for_protocol, build_subject_model, measure_geometry, protocol_parameters

__all__ = ["SyntheticTrial", "GaitTiming", "make_synthetic_trial", "recovery_errors", "template_cloud"]


def recovery_errors(syn: "SyntheticTrial", torques_Nm: np.ndarray, *, trim: int = 5) -> dict[str, dict[str, float]]:
    """Recovered joint torques (n, nv; same model joint names, distal axes) against the
    truth, per joint over the frames without the ``trim`` first and last ones (spline ends):
    ``{"max_rel": max|err| / peak|truth|, "rmse_Nm": RMSE over the three components, "peak_Nm"}``."""
    out = {}
    inner = slice(trim, -trim if trim else None)
    for j in range(2, syn.model.njoints):
        name = syn.model.names[j]
        iv = syn.model.joints[j].idx_v
        truth = syn.joint_moment(name)[inner]
        err = torques_Nm[inner, iv:iv + 3] - truth
        peak = float(np.nanmax(np.abs(truth)))
        out[name] = {"max_rel": float(np.nanmax(np.abs(err)) / peak), "rmse_Nm": float(np.sqrt(np.nanmean(err**2))),
                     "peak_Nm": peak}
    return out


def template_cloud(protocol: str, source_markers: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A marker cloud (label → (3,), m) of ``protocol`` placed from another protocol's markers
    at one frame, by the expressions of ``gaitlib/tables/synthetic_templates.toml``.

    Raises
    ------
    KeyError
        No template for the protocol (the table lists the available ones).
    """
    import tomllib
    from importlib import resources

    from gaitlib.protocols.joint_centres import evaluate_rules

    table = tomllib.loads(resources.files("gaitlib").joinpath("tables/synthetic_templates.toml").read_text("utf-8"))
    if protocol not in table:
        raise KeyError(f"no synthetic template for {protocol!r}; available: {', '.join(table)}")
    entry = table[protocol]
    rules = {**entry.get("aux", {}), **entry["markers"]}
    src = {k: np.asarray(v, float).reshape(1, 3) for k, v in source_markers.items()}
    out = evaluate_rules(rules, src, outputs=list(entry["markers"]))
    return {k: v[0] for k, v in out.items()}


@dataclass(frozen=True)
class GaitTiming:
    """Event times (s) of the synthetic walk: right foot strike ``t0``, then the usual
    sequence with ``stride_s`` per stride and ``double_s`` per double support."""

    t0_s: float = 0.15
    stride_s: float = 1.1
    double_s: float = 0.12

    def events(self, duration_s: float) -> list[tuple[float, str, str]]:
        """(time, side, kind) sorted by time, within (0, duration)."""
        out = []
        half = 0.5 * self.stride_s
        k = 0
        while True:
            base = self.t0_s + k * half
            if base + self.double_s >= duration_s:
                break
            side = "right" if k % 2 == 0 else "left"
            other = "left" if side == "right" else "right"
            out += [(base, side, "foot_strike"), (base + self.double_s, other, "foot_off")]
            k += 1
        return out

    def shares(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """Fraction of G̃ on each foot: 1 on the stance foot in single support, linear from
        the trailing to the leading foot in double support (before the first strike: right 0,
        left 1)."""
        t_s = np.asarray(t_s, float)
        right = np.zeros_like(t_s)
        half = 0.5 * self.stride_s
        k = np.floor((t_s - self.t0_s) / half)
        phase = (t_s - self.t0_s) - k * half
        landing_right = (k % 2 == 0)
        ramp = np.clip(phase / self.double_s, 0.0, 1.0)
        right = np.where(landing_right, ramp, 1.0 - ramp)
        right = np.where(t_s < self.t0_s, 0.0, right)
        return {"right": right, "left": 1.0 - right}


@dataclass(frozen=True)
class SyntheticTrial:
    """A written synthetic trial and its truth (``t_s`` at the marker rate)."""

    path: Path
    protocol: Protocol
    model: pin.Model
    motion: Motion
    torques_Nm: np.ndarray
    feet: dict[str, Wrench]
    marker_labels: tuple[str, ...]
    projection_rounds: int = 0
    projection_change: float = 0.0

    def joint_moment(self, joint: str) -> np.ndarray:
        """Truth torque of a spherical joint, (n, 3), distal-segment axes, N·m."""
        iv = self.model.joints[self.model.getJointId(joint)].idx_v
        return self.torques_Nm[:, iv:iv + 3]


def _reference_configuration(protocol: Protocol, centres, axes: Mapping[str, np.ndarray], model: pin.Model) -> np.ndarray:
    q = pin.neutral(model)
    for b in protocol.bodies:
        jm = model.joints[model.getJointId(b.joint)]
        R = axes[b.segment][0]
        if b.parent is None:
            q[jm.idx_q:jm.idx_q + 3] = centres[b.origin][0]
            q[jm.idx_q + 3:jm.idx_q + 7] = pin.Quaternion(R).coeffs()
        else:
            Rp = axes[protocol.body(b.parent).segment][0]
            q[jm.idx_q:jm.idx_q + 4] = pin.Quaternion(Rp.T @ R).coeffs()
    return q


def _marker_positions(model: pin.Model, q: np.ndarray, local: Mapping[str, tuple[int, np.ndarray]]) -> np.ndarray:
    """World positions (n, n_markers, 3) of markers fixed in bodies (joint id, local point)."""
    data = model.createData()
    out = np.zeros((len(q), len(local), 3))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        for j, (jid, p) in enumerate(local.values()):
            out[k, j] = data.oMi[jid].act(p)
    return out


def _project(proto: Protocol, resolved, model: pin.Model, local, params, t_s: np.ndarray, q_free: np.ndarray,
             *, max_rounds: int = 20, tol_rad: float = 1e-10):
    """The motion the protocol can observe, at the times ``t_s``: markers of the motion
    through the rules, then the weighted consistency solve (Eq. 4.1) on the truth model,
    repeated until the motion no longer changes (a fixed point: the rules applied to its own
    markers give back its joint centres and axes). Segments whose axes the rules borrow from
    a neighbour (a forefoot locked to the hindfoot, a neck that takes the head's v axis, an
    arm's axial rotation from the thorax) follow the rules, as in any real capture.

    Returns the configurations (n, nq), the number of rounds, and the last change of the
    independent coordinates (rad or m). Rule sets that tie a joint centre to a marker of the
    parent and the axes of the child (thesis Table A.1: knee, ankle, elbow) admit such a
    fixed point only for hinge motions about one particular axis; there the iteration does
    not converge and the caller should use the free motion (``project=False``).
    """
    from gaitlib.protocols.targets import Targets
    from gaitlib.motion.consistency import solve_consistency

    spec = proto.targets()
    q = q_free
    z_old = independent_coordinates(model, q)
    change = np.inf
    for rounds in range(1, max_rounds + 1):
        pts = _marker_positions(model, q, local)
        by_id = {mid: pts[:, list(local).index(lab)] for mid, lab in resolved.label_of.items()}
        jc = joint_centres(resolved.markerset, by_id, params=params)
        points = {t.source: jc.values[t.source] for t in spec if t.kind == "point"}
        axes = {t.source: jc.axes(t.source) for t in spec if t.kind == "axes"}
        q = solve_consistency(model, Targets(t_s, points, axes), spec, q0=q[0], tol=1e-13, max_iter=100).q
        z = independent_coordinates(model, q)
        change = float(np.max(np.abs(z - z_old)))
        z_old = z
        if change < tol_rad:
            break
    return q, rounds, change


def make_synthetic_trial(
    path: str | Path,
    protocol: str | Protocol,
    template_m: Mapping[str, np.ndarray],
    *,
    mass_kg: float,
    height_m: float,
    processing: Mapping[str, float] | None = None,
    duration_s: float = 2.4,
    rate_hz: float = 100.0,
    analog_ratio: int = 10,
    speed_m_s: float = 1.2,
    angle_amplitude_rad: float = 0.12,
    timing: GaitTiming = GaitTiming(),
    origin_depth_m: float = 0.04,
    noise_m: float = 0.0,
    seed: int = 0,
    project: bool = True,
) -> SyntheticTrial:
    """Write a synthetic C3D of a protocol with exact ground reactions (module docstring).

    Parameters
    ----------
    path : str or Path
        C3D file to write.
    protocol : str or Protocol
    template_m : mapping
        Marker label → position (3,) in the lab frame (m) at the reference instant; needs
        every marker the protocol's rules use.
    mass_kg, height_m : float
        Subject, written to ``PROCESSING:Bodymass`` / ``Height``.
    processing : mapping, optional
        Further ``PROCESSING`` entries in the file's units (mm), e.g. Plug-in-Gait's
        ``RLegLength``; also used to evaluate the rules of the truth model.
    duration_s, rate_hz, analog_ratio : float, float, int
        Length, marker rate, analog samples per marker frame.
    speed_m_s : float
        Forward speed of the root (lab X).
    angle_amplitude_rad : float
        Peak amplitude of the sinusoidal absolute angles added to every segment.
    timing : GaitTiming
    origin_depth_m : float
        Depth of each plate's sensor origin below its surface (AMTI-like: C3D ``ORIGIN`` z).
    noise_m : float
        Standard deviation of white Gaussian noise added to every marker coordinate (m).
    seed : int
        Seeds the motion and the noise.
    project : bool
        Replace the free motion by the one the protocol's rules can observe (:func:`_project`);
        needed for protocols whose rules borrow axes between segments.
    """
    import ezc3d

    proto = load_protocol(protocol)
    processing = dict(processing or {})
    processing.setdefault("Bodymass", float(mass_kg))
    processing.setdefault("Height", float(height_m) * 1000.0)
    resolved = proto.resolve(template_m)
    if not resolved.ok:
        raise ValueError(f"template lacks markers of protocol {proto.name!r}: {', '.join(resolved.missing)}")
    ms = resolved.markerset
    ref = {mid: np.asarray(template_m[lab], float).reshape(1, 3) for mid, lab in resolved.label_of.items()}
    proto = proto.with_builder("measured")  # the truth is always the subject's measured model
    values, _ = protocol_parameters(resolved, processing, height_m=height_m, mass_kg=mass_kg)
    jc = joint_centres(ms, ref, params=values)
    axes = {b.segment: jc.axes(b.segment) for b in proto.bodies}
    points = {**ref, **jc.values}
    geo = measure_geometry(proto, points, axes)
    bsp = bsp_for_protocol(proto, geo, "de_leva", mass_kg=mass_kg)
    model = build_subject_model(proto, geo, bsp)
    local = {}
    for mid, lab in resolved.label_of.items():
        b = proto.body(ms.markers[mid].segment)
        R, O = axes[b.segment][0], points[b.origin][0]
        local[lab] = (model.getJointId(b.joint), R.T @ (ref[mid][0] - O))

    q_ref = _reference_configuration(proto, points, axes, model)
    z_ref = independent_coordinates(model, q_ref[None])[0]
    scale = np.r_[0.01, 0.01, 0.01, np.full(len(z_ref) - 3, angle_amplitude_rad)]
    wave = SmoothMotion.random(np.zeros(len(z_ref)), scale, seed=seed, harmonics=2)
    n_an = int(round(duration_s * rate_hz)) * analog_ratio
    t_an = np.arange(n_an) / (rate_hz * analog_ratio)
    zs = np.array([wave(t) for t in t_an])  # (n, 3, nz)
    z, zd, zdd = zs[:, 0] + z_ref, zs[:, 1].copy(), zs[:, 2]
    z[:, 0] += speed_m_s * t_an
    zd[:, 0] += speed_m_s
    q, v, a = state_from_independent(model, z, zd, zdd)
    idx = np.arange(0, n_an, analog_ratio)
    projection = (0, 0.0)
    if project:  # at the marker frames, then a quintic interpolating spline through them
        q_m, rounds, change = _project(proto, resolved, model, local, values, t_an[idx], q[idx])
        projection = (rounds, change)
        spline = make_interp_spline(t_an[idx], independent_coordinates(model, q_m), k=5)
        q, v, a = state_from_independent(model, spline(t_an), spline.derivative(1)(t_an), spline.derivative(2)(t_an))
    motion_an = Motion(t_an, q, v, a)
    total = inverse_dynamics(model, motion_an).total
    share = timing.shares(t_an)
    feet = {s: total.scaled(share[s]) for s in ("left", "right")}

    # markers at the marker rate
    labels = tuple(local)
    pts = _marker_positions(model, q[idx], local)
    if noise_m > 0:
        pts = pts + np.random.default_rng(seed + 1).normal(0.0, noise_m, pts.shape)

    # plates: one per foot, 0.6 m wide lanes either side of the walking line, 4 m long
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = labels
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    P = np.ones((4, len(labels), len(idx)))
    P[:3] = (pts * 1000.0).transpose(2, 1, 0)
    c["data"]["points"] = P
    y_mid = float(np.mean(q[:, 1]))
    analog, corners_all, origins = [], [], []
    R_plate = np.diag([1.0, -1.0, -1.0])  # plate axes in lab/C3D axes: x forward, z down
    for side, y0 in (("left", y_mid + 0.3), ("right", y_mid - 0.3)):
        centre = np.array([1.5, y0, 0.0])
        sensor = centre + np.array([0.0, 0.0, -origin_depth_m])
        w = feet[side].at(np.broadcast_to(sensor, (n_an, 3)))
        f_plate = -w.force_N @ R_plate  # on the plate, in plate axes (R_plate^T f, R symmetric)
        m_plate = -w.moment_Nm @ R_plate
        analog.append(np.column_stack([f_plate, m_plate * 1000.0]))
        # corners (C3D order): x = c0 - c1, y = c0 - c3 span the plate frame (gaitlib.io)
        hx, hy = 2.0, 0.3
        cr = [centre + R_plate @ np.array(c_) for c_ in ((hx, hy, 0), (-hx, hy, 0), (-hx, -hy, 0), (hx, -hy, 0))]
        corners_all.append(np.array(cr) * 1000.0)
        origins.append(R_plate.T @ (centre - sensor) * 1000.0)
    A = np.column_stack(analog)  # (n_an, 12)
    c["parameters"]["ANALOG"]["RATE"]["value"] = [rate_hz * analog_ratio]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(f"{k}{i}" for i in (1, 2) for k in ("Fx", "Fy", "Fz", "Mx", "My", "Mz"))
    c["parameters"]["ANALOG"]["UNITS"]["value"] = ["N", "N", "N", "Nmm", "Nmm", "Nmm"] * 2
    c["data"]["analogs"] = A.T[None].astype(float)
    c.add_parameter("FORCE_PLATFORM", "USED", [2])
    c.add_parameter("FORCE_PLATFORM", "TYPE", [2, 2])
    c.add_parameter("FORCE_PLATFORM", "CORNERS", np.stack(corners_all, axis=-1).transpose(1, 0, 2))
    c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.stack(origins, axis=-1))
    c.add_parameter("FORCE_PLATFORM", "CHANNEL", np.arange(1, 13, dtype=float).reshape(2, 6).T)
    for key, value in processing.items():
        c.add_parameter("PROCESSING", key, [float(value)])
    ev = timing.events(duration_s)
    c.add_parameter("EVENT", "USED", [len(ev)])
    c.add_parameter("EVENT", "LABELS", [("Foot Strike" if kind == "foot_strike" else "Foot Off") for _, _, kind in ev])
    c.add_parameter("EVENT", "CONTEXTS", [side.capitalize() for _, side, _ in ev])
    c.add_parameter("EVENT", "TIMES", np.array([[0.0] * len(ev), [t for t, _, _ in ev]]))
    path = Path(path)
    c.write(str(path))

    motion = Motion(t_an[idx], q[idx], v[idx], a[idx])
    feet_m = {s: w.select(idx) for s, w in feet.items()}
    tau = joint_torques(model, motion, feet_m)
    return SyntheticTrial(path=path, protocol=proto, model=model, motion=motion, torques_Nm=tau,
                          feet=feet_m, marker_labels=labels, projection_rounds=projection[0],
                          projection_change=projection[1])
