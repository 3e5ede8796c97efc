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

What real trials carry, each an option (all off by default, so the default trial is the same
bit for bit): white marker noise (``noise_m``); motion content up to ``max_frequency_hz``
(harmonics of the stride frequency, amplitude ∝ 1/k²: every harmonic adds alike to the
accelerations); plate noise (white, ``plate_noise_N`` on each force channel and
``plate_noise_Nm`` on each moment channel) and a zero offset of the vertical force channel
(``plate_offset_N``); and ``plate_layout="overground"``: each plate as long as one contact
of its foot (the first complete one of the right foot, the left foot's next; plate 1 under the
left foot, plate 2 under the right, as in the lanes layout), the feet's other contacts — at
the trial's ends — on the floor, which no plate measures. The ground reaction is the share of
G̃ of step 3 in every layout: its centre of pressure is that of G̃ and need not lie under the
foot (the motion is not a gait), so the plates are sized to hold it.
:func:`make_realistic_trial` combines them (:data:`REALISTIC`: 1.3 s, 1 mm, 12 Hz, 2 N,
0.5 N·m, 5 N, overground, smaller frontal- and transverse-plane motion). The truth (joint torques, foot wrenches) is returned in the
:class:`SyntheticTrial` and can be stored beside the C3D (:meth:`SyntheticTrial.save_truth`).

Units SI inside; the C3D stores mm, N and N·mm as a lab would.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pinocchio as pin
from scipy.interpolate import make_interp_spline

from gaitlib.motion.coordinates import independent_coordinates, state_from_independent
from gaitlib.motion.coordinates import Motion
from gaitlib.kinetics.inverse_dynamics import ANKLE_FRAME, frame_positions, inverse_dynamics, joint_torques
from gaitlib.protocols.joint_centres import joint_centres
from gaitlib.body.model import SmoothMotion
from gaitlib.protocols.protocol import Protocol, load_protocol
from gaitlib.kinetics.wrench import Wrench
from gaitlib.body.subject import bsp_for_protocol, build_subject_model, measure_geometry, protocol_parameters

__all__ = ["REALISTIC", "SyntheticTrial", "GaitTiming", "load_truth", "make_realistic_trial", "make_synthetic_trial",
           "recovery_errors", "template_cloud"]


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

    def contacts(self, duration_s: float) -> dict[str, list[tuple[float, float]]]:
        """Each foot's complete contacts (foot strike, foot off) inside (0, duration), s."""
        ev = self.events(duration_s)
        out: dict[str, list[tuple[float, float]]] = {"left": [], "right": []}
        for t, side, kind in ev:
            if kind != "foot_strike":
                continue
            off = [t2 for t2, s2, k2 in ev if s2 == side and k2 == "foot_off" and t2 > t]
            if off:
                out[side].append((t, off[0]))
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
    mass_kg: float = float("nan")
    plate_windows_s: dict[str, tuple[float, float]] | None = None

    def joint_moment(self, joint: str) -> np.ndarray:
        """Truth torque of a spherical joint, (n, 3), distal-segment axes, N·m."""
        iv = self.model.joints[self.model.getJointId(joint)].idx_v
        return self.torques_Nm[:, iv:iv + 3]

    def joint_moments(self) -> dict[str, np.ndarray]:
        """Truth torque of every non-root joint, name → (n, 3), distal-segment axes, N·m."""
        return {self.model.names[j]: self.joint_moment(self.model.names[j]) for j in range(2, self.model.njoints)}

    def save_truth(self, path: str | Path | None = None) -> Path:
        """Store the known answer beside the C3D (default ``<trial>.truth.npz``): ``t_s``
        (n,), ``torques_Nm`` (n, nv), ``joints`` and ``idx_v`` (each non-root joint and its
        first velocity index), the foot wrenches ``<side>_force_N`` / ``<side>_moment_Nm`` /
        ``<side>_point_m`` (n, 3; moment about the point), ``mass_kg`` and, with the
        overground layout, ``<side>_plate_window_s``. Read back by :func:`load_truth`."""
        path = self.path.with_suffix(".truth.npz") if path is None else Path(path)
        joints = [self.model.names[j] for j in range(2, self.model.njoints)]
        extra = {}
        for side, w in self.feet.items():
            extra.update({f"{side}_force_N": w.force_N, f"{side}_moment_Nm": w.moment_Nm, f"{side}_point_m": w.point_m})
        for side, win in (self.plate_windows_s or {}).items():
            extra[f"{side}_plate_window_s"] = np.asarray(win, float)
        np.savez(path, t_s=self.motion.t_s, torques_Nm=self.torques_Nm, joints=np.array(joints),
                 idx_v=np.array([self.model.joints[j].idx_v for j in range(2, self.model.njoints)]),
                 mass_kg=float(self.mass_kg), **extra)
        return path


def load_truth(path: str | Path) -> dict[str, np.ndarray]:
    """The known answer :meth:`SyntheticTrial.save_truth` stored: ``t_s`` (n,), ``mass_kg``
    and each joint's torque, name → (n, 3) N·m in distal-segment axes, under ``"moments"``."""
    with np.load(Path(path)) as f:
        tau = f["torques_Nm"]
        moments = {str(n): tau[:, i:i + 3] for n, i in zip(f["joints"], f["idx_v"])}
        return {"t_s": f["t_s"], "mass_kg": float(f["mass_kg"]), "moments": moments}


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
    angle_axis_scale: tuple[float, float, float] = (1.0, 1.0, 1.0),
    root_amplitude_m: float | tuple[float, float, float] = 0.01,
    timing: GaitTiming = GaitTiming(),
    origin_depth_m: float = 0.04,
    noise_m: float = 0.0,
    seed: int = 0,
    project: bool = True,
    max_frequency_hz: float | None = None,
    harmonics_amplitude_rad: float = 0.25,
    plate_noise_N: float = 0.0,
    plate_noise_Nm: float = 0.0,
    plate_offset_N: float = 0.0,
    plate_layout: str = "lanes",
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
    angle_axis_scale : (float, float, float)
        Factors on that amplitude (and on ``harmonics_amplitude_rad``) for the rotations about
        lab X, Y, Z (α, β, γ: frontal, sagittal, transverse plane). Default: the same for all.
    root_amplitude_m : float or (float, float, float)
        Peak amplitude of the sinusoidal sway of the root position along lab X, Y, Z (m), on
        top of the walk at ``speed_m_s``.
    timing : GaitTiming
    origin_depth_m : float
        Depth of each plate's sensor origin below its surface (AMTI-like: C3D ``ORIGIN`` z).
    noise_m : float
        Standard deviation of white Gaussian noise added to every marker coordinate (m).
    seed : int
        Seeds the motion and the noise (each option its own stream, so adding one changes
        none of the others).
    project : bool
        Replace the free motion by the one the protocol's rules can observe (:func:`_project`);
        needed for protocols whose rules borrow axes between segments.
    max_frequency_hz : float, optional
        Add to every segment's absolute angles the harmonics k = 2, 3, … of the stride
        frequency ``1 / timing.stride_s`` up to this frequency (Hz), amplitude
        ``harmonics_amplitude_rad · (m_lightest / m_segment) · U(0.5, 1) / k²`` (times
        ``angle_axis_scale``), random phases
        (the root's path stays smooth). The 1/k² fall is that of a periodic curve with kinks
        (a foot's heel strike and toe off): every harmonic adds about as much angular
        acceleration; the mass factor puts the fast content where gait has it, in the light
        distal segments, and keeps the ground reaction's centre of pressure near the body.
        Default: none (the base motion's sines lie below 2 Hz).
    harmonics_amplitude_rad : float
        Amplitude scale of those harmonics for the lightest segment (default 0.25 rad: a
        foot's swing of about 30° over a stride).
    plate_noise_N, plate_noise_Nm : float
        Standard deviation of white Gaussian noise on each force channel (N) and each moment
        channel (N·m, about the sensor origin) of each plate, over the whole trial.
    plate_offset_N : float
        Zero offset of each plate's vertical force channel (N, positive: reads a load that is
        not there), over the whole trial; moments unchanged.
    plate_layout : {"lanes", "overground"}
        ``"lanes"``: one 4 m × 0.6 m plate per foot either side of the walking line, carrying
        that foot's whole load. ``"overground"``: one plate per foot (the same lanes, left
        foot on plate 1) that carries only one contact of it: the first complete right
        contact in the trial and the left one that follows (:meth:`GaitTiming.contacts`), as
        long as that contact's ankle travel (−0.15/+0.3 m) and its centre of pressure
        (±0.05 m) need; the feet's other contacts are on the floor.

    Raises
    ------
    ValueError
        A template lacking markers, an unknown ``plate_layout``, or (overground) a foot
        without a complete contact inside the trial.
    """
    import ezc3d

    if plate_layout not in ("lanes", "overground"):
        raise ValueError(f"plate_layout {plate_layout!r}: use 'lanes' or 'overground'")
    windows = None
    if plate_layout == "overground":
        contacts = timing.contacts(duration_s)
        missing = [side for side in ("right", "left") if not contacts[side]]
        if missing:
            raise ValueError(f"overground plates: no complete {' or '.join(missing)} contact within {duration_s:g} s "
                             f"(timing {timing}); lengthen the trial or move t0_s")
        right = contacts["right"][0]
        left = next((c for c in contacts["left"] if c[0] > right[0]), contacts["left"][0])
        windows = {"right": right, "left": left}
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
    axis_scale = np.tile(np.asarray(angle_axis_scale, float), (len(z_ref) - 3) // 3)  # (α, β, γ) per segment
    scale = np.r_[np.broadcast_to(np.asarray(root_amplitude_m, float), (3,)), angle_amplitude_rad * axis_scale]
    wave = SmoothMotion.random(np.zeros(len(z_ref)), scale, seed=seed, harmonics=2)
    n_an = int(round(duration_s * rate_hz)) * analog_ratio
    t_an = np.arange(n_an) / (rate_hz * analog_ratio)
    zs = np.array([wave(t) for t in t_an])  # (n, 3, nz)
    if max_frequency_hz is not None:
        mass = np.array([model.inertias[j].mass for j in range(1, model.njoints)])
        hf_scale = np.r_[np.zeros(3), np.repeat(harmonics_amplitude_rad * mass.min() / mass, 3) * axis_scale]
        zs = zs + _stride_harmonics(hf_scale, 1.0 / timing.stride_s, float(max_frequency_hz), t_an, seed=seed)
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
    plate_rng = np.random.default_rng([seed, 3]) if (plate_noise_N > 0 or plate_noise_Nm > 0) else None
    for side, y0 in (("left", y_mid + 0.3), ("right", y_mid - 0.3)):
        hx, hy = 2.0, 0.3
        centre = np.array([1.5, y0, 0.0])
        carried = feet[side]
        if windows is not None:  # the plate under one contact of its foot only
            on = (t_an >= windows[side][0]) & (t_an <= windows[side][1])
            carried = carried.scaled(on.astype(float))
            x0, x1 = _overground_extent(model, q, carried, side, on)
            centre, hx = np.array([0.5 * (x0 + x1), y0, 0.0]), 0.5 * (x1 - x0)
        sensor = centre + np.array([0.0, 0.0, -origin_depth_m])
        w = carried.at(np.broadcast_to(sensor, (n_an, 3)))
        f_plate = -w.force_N @ R_plate  # on the plate, in plate axes (R_plate^T f, R symmetric)
        m_plate = -w.moment_Nm @ R_plate
        if plate_rng is not None:
            f_plate = f_plate + plate_rng.normal(0.0, plate_noise_N, f_plate.shape)
            m_plate = m_plate + plate_rng.normal(0.0, plate_noise_Nm, m_plate.shape)
        if plate_offset_N:
            f_plate = f_plate + np.array([0.0, 0.0, float(plate_offset_N)])
        analog.append(np.column_stack([f_plate, m_plate * 1000.0]))
        # corners (C3D order): x = c0 - c1, y = c0 - c3 span the plate frame (gaitlib.io)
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
                          projection_change=projection[1], mass_kg=float(mass_kg), plate_windows_s=windows)


def _stride_harmonics(scale: np.ndarray, f0_hz: float, f_max_hz: float, t_s: np.ndarray, *,
                      seed: int) -> np.ndarray:
    """Harmonics k = 2 … ⌊f_max / f0⌋ of ``f0_hz`` on every coordinate with a non-zero
    ``scale``, amplitude ``scale · U(0.5, 1) / k²``, random phases (seeded, stream ``[seed, 2]``): (n, 3, nz) value,
    first and second derivative at ``t_s``."""
    ks = np.arange(2, int(np.floor(f_max_hz / f0_hz + 1e-9)) + 1)
    out = np.zeros((len(t_s), 3, len(scale)))
    if not len(ks):
        return out
    rng = np.random.default_rng([seed, 2])
    amp = np.asarray(scale, float)[:, None] * rng.uniform(0.5, 1.0, (len(scale), len(ks))) / ks**2
    phase = rng.uniform(0.0, 2 * np.pi, (len(scale), len(ks)))
    w = 2 * np.pi * f0_hz * ks  # (H,)
    arg = t_s[:, None, None] * w + phase  # (n, nz, H)
    out[:, 0] = (amp * np.sin(arg)).sum(-1)
    out[:, 1] = (amp * w * np.cos(arg)).sum(-1)
    out[:, 2] = -(amp * w**2 * np.sin(arg)).sum(-1)
    return out


def _overground_extent(model: pin.Model, q: np.ndarray, carried: Wrench, side: str, on: np.ndarray,
                       *, back_m: float = 0.15, ahead_m: float = 0.3, cop_margin_m: float = 0.05,
                       cop_load_N: float = 50.0) -> tuple[float, float]:
    """Lab-X extent (m) of an overground plate: the foot's ankle travel over the contact
    (``on``, analog samples) from ``back_m`` behind to ``ahead_m`` ahead (heel to toes), and
    the centre of pressure of what it carries wherever its vertical load exceeds
    ``cop_load_N``, within ``cop_margin_m``."""
    ankle_x = frame_positions(model, q[on], ANKLE_FRAME[side])[:, 0]
    w0 = carried.at(np.zeros((len(q), 3)))
    loaded = on & (w0.force_N[:, 2] > cop_load_N)
    lo, hi = ankle_x.min() - back_m, ankle_x.max() + ahead_m
    if loaded.any():
        cop_x = -w0.moment_Nm[loaded, 1] / w0.force_N[loaded, 2]  # about the lab origin, on z = 0
        lo, hi = min(lo, cop_x.min() - cop_margin_m), max(hi, cop_x.max() + cop_margin_m)
    return float(lo), float(hi)


#: Options of :func:`make_synthetic_trial` that make a synthetic trial carry what a real
#: overground trial does: 1.3 s (one right and one left plate contact, the first right
#: strike at 40 ms), 1 mm marker noise, angle harmonics up to 12 Hz, plate noise 2 N and
#: 0.5 N·m, a 5 N vertical offset, overground plates; frontal- and transverse-plane rotations
#: a quarter and a half of the sagittal ones and a 3 mm lateral sway of the root, as in gait,
#: which keeps the centre of pressure of the (not gait-like) synthetic ground reaction within
#: about 0.1 m of the walking line. Typical magnitudes, not measured on one lab: passive-marker
#: noise of about a millimetre, the bandwidth where gait kinematics end (Winter 2009, Section
#: 3.4.4), amplifier and vibration noise of a few N.
REALISTIC = MappingProxyType({
    "duration_s": 1.3,
    "timing": GaitTiming(t0_s=0.04),
    "noise_m": 0.001,
    "max_frequency_hz": 12.0,
    "angle_axis_scale": (0.25, 1.0, 0.5),
    "root_amplitude_m": (0.01, 0.003, 0.01),
    "plate_noise_N": 2.0,
    "plate_noise_Nm": 0.5,
    "plate_offset_N": 5.0,
    "plate_layout": "overground",
})


def make_realistic_trial(path: str | Path, protocol: str | Protocol, template_m: Mapping[str, np.ndarray], *,
                         mass_kg: float, height_m: float, seed: int = 0, **options) -> SyntheticTrial:
    """:func:`make_synthetic_trial` with :data:`REALISTIC` (any of its options, or another
    option of :func:`make_synthetic_trial`, overridden by keyword); seeded."""
    return make_synthetic_trial(path, protocol, template_m, mass_kg=mass_kg, height_m=height_m, seed=seed,
                                **{**REALISTIC, **options})
