"""Per-stride, time-normalised curves of the IDA (ground reaction in % body weight, sagittal
joint moments in N·m/kg, sagittal joint angles in degrees) and their CSV file
(``results/ida_strides.csv``)."""

from __future__ import annotations

import numpy as np

from gaitlib.kinetics.pipeline import TrialIDA
from gaitlib.motion import events as gevents

__all__ = [
    "stride_curves",
    "write_stride_csv",
]


#: Sign making each sagittal moment of :func:`gaitlib.studies.pig.our_sagittal` extensor (hip, knee) /
#: plantarflexor (ankle) positive.
EXTENSOR_SIGN = {"hip": 1.0, "knee": -1.0, "ankle": 1.0}


STRIDE_CSV_COLUMNS = ("side", "stride", "pct_stride", "Fx_pctBW", "Fy_pctBW", "Fz_pctBW",
                      "hip_Nm_per_kg", "knee_Nm_per_kg", "ankle_Nm_per_kg",
                      "hip_flexion_deg", "knee_flexion_deg", "ankle_dorsiflexion_deg")


def stride_curves(res: TrialIDA, *, method: str = "cfp", n_points: int = 101) -> list[dict]:
    """Per-stride, time-normalised curves of each leg (foot strike to next foot strike of the
    same foot, ``n_points`` from 0 to 100 %): the foot's ground reaction from ``method`` in %
    body weight (lab axes: X forward, Y left, Z up; not mirrored), the sagittal hip, knee and
    ankle moments in N·m/kg, extensor / plantarflexor positive, and the sagittal joint angles in
    degrees (hip and knee flexion, ankle dorsiflexion positive; :func:`gaitlib.motion.angles.sagittal_angles_deg`
    on the consistent motion, defined on every stride). Every stride of the trial's
    events is kept; where the method is undefined (a double support it skipped because a plate
    carried both feet) the values are NaN.

    Returns
    -------
    list of dict
        One row per (side, stride, point), keys :data:`STRIDE_CSV_COLUMNS`.
    """
    from gaitlib.motion.angles import sagittal_angles_deg
    from gaitlib.motion.events import stride_normalised
    from gaitlib.studies.pig import our_sagittal

    mass = res.trial.subject.require_mass()
    t = res.motion.t_s
    moments = our_sagittal(res.model, res.torques[method])
    rows = []
    for side in ("left", "right"):
        force = res.foot_wrench_at_ankle(method, side).force_N * (100.0 / (mass * 9.81))
        cols = [stride_normalised(force[:, k], t, gevents.strides(res.trial.events, side), n_points=n_points)
                for k in range(3)]
        cols += [stride_normalised(EXTENSOR_SIGN[j] * moments[(j, side)] / mass, t,
                                   gevents.strides(res.trial.events, side), n_points=n_points)
                 for j in ("hip", "knee", "ankle")]
        angles = sagittal_angles_deg(res.model, res.motion.q, side)
        cols += [stride_normalised(angles[j], t, gevents.strides(res.trial.events, side), n_points=n_points)
                 for j in ("hip", "knee", "ankle")]
        per = np.stack(cols, axis=-1)  # (n_strides, n_points, 9)
        pct = np.linspace(0.0, 100.0, n_points)
        for k, stride in enumerate(per):
            rows += [dict(zip(STRIDE_CSV_COLUMNS, (side, k + 1, p, *v))) for p, v in zip(pct, stride)]
    return rows


def write_stride_csv(rows: list[dict], path) -> None:
    """Write :func:`stride_curves` rows as CSV (6 significant digits, so rebuilding is exact)."""
    from pathlib import Path

    lines = [",".join(STRIDE_CSV_COLUMNS)]
    for r in rows:
        lines.append(",".join(str(r[c]) if c in ("side", "stride") else f"{r[c]:.6g}" for c in STRIDE_CSV_COLUMNS))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
