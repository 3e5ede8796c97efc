"""The chain's estimates against the force plates (thesis Section 4.4–4.5): RMSE of the
total wrench G̃ against the plate sum (Table 4.1 / Fig. 4.8, and on the thesis's window), of the
stance foot's wrench in single support, of each sharing method's foot wrenches in double
support (Tables 4.2–4.3), the double-support curves and the plate-lag scan."""

from __future__ import annotations

import numpy as np

from gaitlib.kinetics.inverse_dynamics import rmse
from gaitlib.kinetics.pipeline import TrialIDA
from gaitlib.kinetics.plates import SIDES, NoPlatesError
from gaitlib.motion import events as gevents
from gaitlib.motion.events import Phase

__all__ = [
    "COMPONENTS",
    "total_wrench_table",
    "thesis_windows",
    "total_wrench_thesis_window",
    "clean_single_supports",
    "table_4_1_rmse",
    "sharing_rmse_table",
    "double_support_curves",
    "plate_lag_scan",
]


COMPONENTS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def _stats(rows: list[np.ndarray]) -> dict[str, dict[str, float]]:
    arr = np.array(rows).reshape(-1, len(COMPONENTS))
    if not len(arr):
        return {c: {"mean": float("nan"), "sd": float("nan")} for c in COMPONENTS}
    return {c: {"mean": float(np.nanmean(arr[:, i])), "sd": float(np.nanstd(arr[:, i], ddof=1)) if len(arr) > 1 else 0.0}
            for i, c in enumerate(COMPONENTS)}


def total_wrench_table(res: TrialIDA) -> dict:
    """RMSE of G̃ against the sum of both plates, about the ground projection of J1, per
    stride (left foot strike to left foot strike) in single and in double support (analogue
    of thesis Table 4.1 / Fig. 4.8), with mean ± SD over strides.

    Returns
    -------
    dict
        ``{"per_stride": [{"start_s", "single": {comp: rmse}, "double": {…}}],
        "single_support": {comp: {"mean", "sd"}}, "double_support": {…}}``.
    """
    tot, fp = res.ground_total(), res.plates_total()
    g, p = tot.vector, fp.vector
    t = res.motion.t_s
    per, single, double = [], [], []
    for st in gevents.strides(res.trial.events, "left"):
        in_stride = (t >= st.start_s) & (t <= st.end_s)
        row = {"start_s": st.start_s}
        for kind, acc in (("single", single), ("double", double)):
            m = np.zeros_like(in_stride)
            for ph in res.phases:
                if ph.kind == kind:
                    m |= res.phase_mask(ph)
            m &= in_stride
            e = rmse(p[m], g[m])
            acc.append(e)
            row[kind] = dict(zip(COMPONENTS, map(float, e)))
        per.append(row)
    return {"per_stride": per, "single_support": _stats(single), "double_support": _stats(double)}


def thesis_windows(res: TrialIDA) -> list[tuple[Phase, Phase, Phase]]:
    """Every run single support → double support → single support of the trial: the window
    of the thesis's total-wrench comparison (Section 4.4, Fig. 4.7: from the toe off of one
    foot, through one double support, to the heel strike of the other foot)."""
    ph = res.phases
    return [(a, b, c) for a, b, c in zip(ph[:-2], ph[1:-1], ph[2:])
            if (a.kind, b.kind, c.kind) == ("single", "double", "single")]


def total_wrench_thesis_window(res: TrialIDA) -> dict:
    """RMSE of G̃ against the plate sum, about the ground projection of J1, on the thesis's
    window (:func:`thesis_windows`), one RMSE per window, mean ± SD over windows (the thesis's
    24.1 N in Fz is one such window). The sum of the two belt plates is the whole ground
    reaction even when a foot spans both belts, so no window is excluded.

    Returns
    -------
    dict
        ``{"per_window": [{"start_s", "end_s", comp: rmse}], "mean": {comp}, "sd": {comp}, "n_windows"}``.
    """
    g, p = res.ground_total().vector, res.plates_total().vector
    t = res.motion.t_s
    rows, per = [], []
    for a, _, c in thesis_windows(res):
        m = (t >= a.start_s) & (t <= c.end_s)
        e = rmse(p[m], g[m])
        rows.append(e)
        per.append({"start_s": a.start_s, "end_s": c.end_s, **dict(zip(COMPONENTS, map(float, e)))})
    st = _stats(rows)
    return {"per_window": per, "mean": {c: st[c]["mean"] for c in COMPONENTS},
            "sd": {c: st[c]["sd"] for c in COMPONENTS}, "n_windows": len(rows)}


def clean_single_supports(res: TrialIDA, *, threshold_N: float = 20.0) -> list[tuple[Phase, np.ndarray]]:
    """The frames of each single support in which the stance foot is alone on its own plate.

    A foot that lands across the belt gap loads the other foot's plate too; those frames are
    recognised in the data by the swinging foot's plate carrying ``threshold_N`` or more
    (the plate-contact threshold of :func:`gaitlib.motion.events.detect_events_plates`).

    Returns
    -------
    list of (Phase, ndarray of bool (n,))
        One entry per single support with at least one such frame.
    """
    if res.plates is None:
        raise NoPlatesError(f"{res.trial.path}: no force plates")
    out = []
    for ph in res.phases:
        if ph.kind != "single":
            continue
        swing = SIDES[1] if ph.stance == SIDES[0] else SIDES[0]
        m = res.phase_mask(ph) & (np.abs(res.plates[swing].force_N[:, 2]) < threshold_N)
        if m.any():
            out.append((ph, m))
    return out


def table_4_1_rmse(res: TrialIDA) -> dict:
    """Analogue of thesis Table 4.1: in single support the stance foot carries G̃; its RMSE
    against that foot's own plate, moments about the stance ankle, over the frames of each
    single support where the foot is alone on its plate (:func:`clean_single_supports`),
    mean ± SD over the single supports of each stance foot.

    Returns
    -------
    dict
        ``{side: {comp: mean}, f"{side}_sd": {comp: sd}, "n_phases": {side: int}}``.
    """
    tot = res.ground_total()
    rows: dict[str, list[np.ndarray]] = {s: [] for s in SIDES}
    for ph, m in clean_single_supports(res):
        est = tot.at(res.ankle_m[ph.stance]).vector
        rows[ph.stance].append(rmse(res.plate_at_ankle(ph.stance).vector[m], est[m]))
    out: dict = {"n_phases": {s: len(v) for s, v in rows.items()}}
    for side, r in rows.items():
        st = _stats(r)
        out[side] = {c: st[c]["mean"] for c in COMPONENTS}
        out[f"{side}_sd"] = {c: st[c]["sd"] for c in COMPONENTS}
    return out


def sharing_rmse_table(res: TrialIDA) -> dict:
    """RMSE of each method's trailing and leading foot wrench against the measured plate of
    that foot, moments about the foot's ankle, over every double support the method shared
    (analogue of thesis Tables 4.2–4.3).

    Returns
    -------
    dict
        ``{method: {"trailing": {comp: mean}, "leading": {…}, "trailing_sd": …,
        "leading_sd": …, "n_double_supports": int, "per_double_support": [...]}}``.
    """
    out = {}
    ref = {s: res.plate_at_ankle(s).vector for s in SIDES}
    shared_by_all = [ph for ph in res.sharing[next(iter(res.sharing))].shared
                     if all(ph in s.shared for s in res.sharing.values())]
    for method in res.sharing:
        est = {s: res.foot_wrench_at_ankle(method, s).vector for s in SIDES}
        rows = {"trailing": [], "leading": []}
        per = []
        for ph in shared_by_all:
            m = res.phase_mask(ph)
            e_tr = rmse(ref[ph.trailing][m], est[ph.trailing][m])
            e_ld = rmse(ref[ph.leading][m], est[ph.leading][m])
            rows["trailing"].append(e_tr)
            rows["leading"].append(e_ld)
            per.append({"start_s": ph.start_s, "trailing": ph.trailing,
                        "trailing_rmse": dict(zip(COMPONENTS, map(float, e_tr))),
                        "leading_rmse": dict(zip(COMPONENTS, map(float, e_ld)))})
        st_tr, st_ld = _stats(rows["trailing"]), _stats(rows["leading"])
        out[method] = {
            "trailing": {c: st_tr[c]["mean"] for c in COMPONENTS},
            "leading": {c: st_ld[c]["mean"] for c in COMPONENTS},
            "trailing_sd": {c: st_tr[c]["sd"] for c in COMPONENTS},
            "leading_sd": {c: st_ld[c]["sd"] for c in COMPONENTS},
            "n_double_supports": len(shared_by_all),
            "per_double_support": per,
        }
    return out


#: Components that change sign under a reflection in the sagittal plane (y → −y): the
#: medio-lateral force and, as a moment is a pseudovector, the moments about x and z.
MIRRORED_COMPONENTS = (1, 3, 5)


def double_support_curves(res: TrialIDA, *, role: str = "trailing", n_points: int = 51,
                          mirror_left: bool = True) -> dict[str, list[np.ndarray]]:
    """The wrench of the ``role`` foot ("trailing" or "leading"; moments about its ankle) over
    every double support shared by all methods, resampled to ``n_points`` from 0 to 100 % of
    the double support; key ``plates`` holds the measured plate of that foot.

    With ``mirror_left`` a left foot's Fy, Mx and Mz are negated (its wrench reflected in the
    sagittal plane), so that both feet read alike: +Fy medial, and Mx, Mz of the same sense as
    on the right foot.

    Returns
    -------
    dict
        ``{"plates" | method: [array (n_points, 6) per double support]}``.
    """
    if role not in ("trailing", "leading"):
        raise ValueError(f"role must be 'trailing' or 'leading', not {role!r}")
    t = res.motion.t_s
    series = {"plates": {s: res.plate_at_ankle(s).vector for s in SIDES}}
    for method in res.sharing:
        series[method] = {s: res.foot_wrench_at_ankle(method, s).vector for s in SIDES}
    phases = [ph for ph in res.sharing[next(iter(res.sharing))].shared
              if all(ph in s.shared for s in res.sharing.values())]
    out: dict[str, list[np.ndarray]] = {k: [] for k in series}
    for ph in phases:
        side = ph.trailing if role == "trailing" else ph.leading
        tt = np.linspace(ph.start_s, ph.end_s, n_points)
        sign = np.ones(6)
        if mirror_left and side == "left":
            sign[list(MIRRORED_COMPONENTS)] = -1.0
        for key, by_side in series.items():
            x = by_side[side]
            out[key].append(sign * np.column_stack([np.interp(tt, t, x[:, i]) for i in range(6)]))
    return out


def plate_lag_scan(res: TrialIDA, lags_ms: np.ndarray) -> dict[str, np.ndarray]:
    """RMSE of G̃ against the plate sum (Fx, Fz; whole trial) when the plates are shifted by
    each lag (positive = plate sample taken later than the kinematics), to detect a timing
    offset between the analog and the marker streams. Plates are interpolated at the analog
    rate; nothing is changed in the data.

    Returns
    -------
    dict
        ``{"lag_ms", "Fx", "Fz"}`` arrays.
    """
    if res.plates is None:
        raise NoPlatesError(f"{res.trial.path}: no force plates")
    ta = res.trial.analog_time_s
    total = sum(p.force_N for p in res.trial.plates)
    g = res.ida.total.force_N
    t = res.motion.t_s
    inner = slice(10, -10)
    out = {"lag_ms": np.asarray(lags_ms, float), "Fx": [], "Fz": []}
    for lag in out["lag_ms"]:
        for i, key in ((0, "Fx"), (2, "Fz")):
            fp = np.interp(t + lag / 1000.0, ta, total[:, i])
            out[key].append(float(rmse(fp[inner], g[inner, i])))
    return {k: np.asarray(v) for k, v in out.items()}
