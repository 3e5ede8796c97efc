"""Joint angles of a model motion and their comparison with Plug-in-Gait's stored angles.

Our joint angle of a spherical joint is the Cardan decomposition of the rotation of the
distal body relative to the proximal one, ``R = R_v(α) R_u(β) R_w(γ)`` in the proximal
body's axes (u forward, v left, w up in the reference posture; thesis Section 3.2): α about
the medio-lateral axis (sagittal), β about the antero-posterior axis (frontal), γ about the
long axis (transverse). With identity joint placements the relative rotation is the joint's
own configuration. Plug-in-Gait reports the same sequence (flexion, ab/adduction, rotation)
in its own segment axes, with the signs of ``gaitlib/tables/pig_outputs.toml``.

References
----------
Grood, E. S. & Suntay, W. J. (1983). A joint coordinate system for the clinical description
of three-dimensional motions. J. Biomech. Eng. 105, 136–144. Vicon (2017), Plug-in Gait
Reference Guide.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pinocchio as pin

from gaitlib.io.trial import Trial

__all__ = ["PigAngleComparison", "cardan_vuw", "compare_with_pig", "joint_angles", "sagittal_angles_deg"]

SIDES = {"left": ("L", "l"), "right": ("R", "r")}


def cardan_vuw(R: np.ndarray) -> np.ndarray:
    """Angles (α, β, γ) of ``R = R_y(α) R_x(β) R_z(γ)`` (v = y, u = x, w = z), rad, shape
    (..., 3); β in [−π/2, π/2]."""
    R = np.asarray(R, dtype=float)
    alpha = np.arctan2(R[..., 0, 2], R[..., 2, 2])
    beta = np.arcsin(np.clip(-R[..., 1, 2], -1.0, 1.0))
    gamma = np.arctan2(R[..., 1, 0], R[..., 1, 1])
    return np.stack([alpha, beta, gamma], axis=-1)


def joint_angles(model: pin.Model, q: np.ndarray, joint: str) -> np.ndarray:
    """Cardan v-u-w angles (rad) of a spherical joint over a configuration history, (n, 3)."""
    jm = model.joints[model.getJointId(joint)]
    if jm.nq != 4:
        raise ValueError(f"joint {joint!r} of model {model.name!r} is not spherical")
    quat = np.asarray(q)[:, jm.idx_q:jm.idx_q + 4]
    R = np.array([pin.Quaternion(x[3], x[0], x[1], x[2]).toRotationMatrix() for x in quat])
    return cardan_vuw(R)


def _pig_table() -> dict:
    return tomllib.loads(resources.files("gaitlib").joinpath("tables/pig_outputs.toml").read_text("utf-8"))["angles"]


def sagittal_angles_deg(model: pin.Model, q: np.ndarray, side: str) -> dict[str, np.ndarray]:
    """Hip and knee flexion and ankle dorsiflexion (deg, the clinical signs of
    ``tables/pig_outputs.toml``) of one leg over a configuration history, ``{joint: (n,)}``."""
    s = SIDES[side][1]
    return {name: spec["sign"] * np.degrees(joint_angles(model, q, f"{spec['joint']}_{s}")[:, 0])
            for name, spec in _pig_table().items()}


@dataclass(frozen=True)
class PigAngleComparison:
    """Sagittal angles, ours vs Plug-in-Gait, per joint (both sides pooled).

    ``rows[joint]`` = {``r``, ``rmse_deg``, ``rmse_offset_removed_deg``, ``offset_deg``,
    ``n_frames``}; ``curves[(joint, side)]`` = (ours_deg, pig_deg), each (n_frames,).
    """

    rows: dict[str, dict[str, float]]
    curves: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]


def compare_with_pig(trial: Trial, model: pin.Model, q: np.ndarray, *, valid: np.ndarray | None = None) -> PigAngleComparison:
    """Our hip, knee and ankle sagittal angles against the Plug-in-Gait angles of the file.

    Parameters
    ----------
    trial : Trial
        With Plug-in-Gait angle outputs (``trial.output_labels``).
    model, q : the subject model and its consistent configurations (n_frames, nq).
    valid : bool array (n_frames,), optional
        Frames to use (e.g. where no segment was undetermined).

    Returns
    -------
    PigAngleComparison
        ``offset_deg`` is the mean difference (ours − PiG): Plug-in-Gait's foot axis carries
        the static plantarflexion offset of its calibration, ours follows heel → toe.
    """
    table = _pig_table()
    ours_by_side = {side: sagittal_angles_deg(model, q, side) for side in SIDES}
    rows, curves = {}, {}
    for name, spec in table.items():
        ours_all, pig_all = [], []
        for side, (S, s) in SIDES.items():
            found = [lab.format(S=S) for lab in (spec["label"], *spec.get("aliases", ()))
                     if lab.format(S=S) in trial.output_labels]
            if not found:
                continue
            label = found[0]
            pig = np.degrees(trial.model_output(label).values[:, 0])
            ours = ours_by_side[side][name]
            ok = np.isfinite(pig) & np.isfinite(ours) & (True if valid is None else valid)
            curves[(name, side)] = (ours, pig)
            ours_all.append(ours[ok])
            pig_all.append(pig[ok])
        if not ours_all:
            continue
        a, b = np.concatenate(ours_all), np.concatenate(pig_all)
        d = a - b
        rows[name] = {"r": float(np.corrcoef(a, b)[0, 1]), "rmse_deg": float(np.sqrt(np.mean(d**2))),
                      "offset_deg": float(d.mean()), "rmse_offset_removed_deg": float(np.std(d)),
                      "n_frames": int(a.size)}
    return PigAngleComparison(rows, curves)
