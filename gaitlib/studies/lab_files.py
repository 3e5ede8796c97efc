"""A lab's own file through the default chain, checked against the Plug-in-Gait outputs the lab
stored in it (the chapter "Running it on a lab's files").

:func:`run_lab_file` runs :func:`gaitlib.kinetics.pipeline.run_ida` with the default
plate-driven method and the thesis's CFP on the same motion, and gathers what a gait lab looks
at: where each foot's wrench came from, the dynamic residual between markers and plates, the
plates' weighing of the subject, and the agreement of our sagittal moments and angles with
Plug-in-Gait's on the single supports where both take the same plate
(:func:`gaitlib.studies.pig.lab_file_agreement`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gaitlib.io.trial import Trial, load_trial
from gaitlib.kinetics.pipeline import TrialIDA, run_ida
from gaitlib.kinetics.plate_driven import DynamicResidual, plate_weight_kg
from gaitlib.motion.angles import compare_with_pig
from gaitlib.studies.pig import lab_file_agreement, stride_curves_against_pig

__all__ = ["LabFileRun", "agreement_rows", "run_lab_file"]


@dataclass(frozen=True)
class LabFileRun:
    """Everything the chapter shows of one file (see the module docstring)."""

    name: str
    trial: Trial
    res: TrialIDA
    weighed_kg: float | None
    weighed_on: str
    residual: DynamicResidual
    agreement: dict
    angles: dict
    curves: dict
    curves_cfp: dict

    def summary_row(self) -> dict:
        t = self.trial
        return {"file": self.name, "protocol": self.res.protocol.protocol.name, "frames": t.n_frames,
                "rate_Hz": t.marker_rate_hz, "plates": len(t.plates), "mass_kg": t.subject.mass_kg,
                "plates_weigh_kg": self.weighed_kg, "weighed_on": self.weighed_on}

    def source_rows(self) -> list[dict]:
        counts = self.res.sharing["plates"].source_counts()
        return [{"file": self.name, "foot": side, **c} for side, c in counts.items()]


def run_lab_file(path: str | Path, *, name: str | None = None) -> LabFileRun:
    """Run a C3D with Plug-in-Gait outputs through the default chain (plates) and CFP."""
    trial = load_trial(path)
    res = run_ida(trial, methods=("plates", "cfp"))
    weighed, how = plate_weight_kg(trial, res.protocol.feet, res.phases, excluded=res.excluded)
    angles = compare_with_pig(trial, res.model, res.motion.q, valid=~res.consistency.undetermined_frames).rows
    return LabFileRun(
        name=name or Path(path).stem, trial=trial, res=res, weighed_kg=weighed, weighed_on=how,
        residual=res.dynamic_residual(), agreement=lab_file_agreement(res, methods=("plates", "cfp")),
        angles={j: {k: v[k] for k in ("r", "rmse_deg", "offset_deg")} for j, v in angles.items()},
        curves=stride_curves_against_pig(res, method="plates"),
        curves_cfp=stride_curves_against_pig(res, method="cfp"),
    )


def agreement_rows(runs: list[LabFileRun], *, variant: str = "filtered") -> list[dict]:
    """One row per file, method and joint: r and RMSE (N·m/kg) against Plug-in-Gait
    (``variant``: ``"filtered"`` like ours, or ``"as_stored"``)."""
    rows = []
    for run in runs:
        for method, by_joint in run.agreement[variant].items():
            for joint, v in by_joint.items():
                rows.append({"file": run.name, "method": method, "joint": joint, "r": v["r"],
                             "RMSE_Nm_per_kg": v["rmse_Nm_per_kg"], "bias_Nm_per_kg": v["mean_difference_Nm_per_kg"],
                             "frames": v["n_frames"]})
    return rows
