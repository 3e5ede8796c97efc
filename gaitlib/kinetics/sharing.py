"""The double-support sharing problem (thesis Sections 4.4–4.5): how the ground reaction is
divided between the feet (wrenches: :class:`gaitlib.kinetics.wrench.Wrench`).

Sharing methods, each returning the trailing-foot and leading-foot wrenches over one double
support (from the heel strike ``t_h`` of the leading foot to the toe off ``t_t`` of the
trailing foot):

* :func:`share_cfp_two_plates` — corrected force plates, Eq. (4.8): the residual between the
  inverse-dynamics total wrench and the sum of both plates is added to the plates, all of it
  to the trailing foot at ``t_h`` and all of it to the leading foot at ``t_t``.
* :func:`share_cfp_one_plate` — corrected force plates with one plate, Eq. (4.9)–(4.11).
* :func:`share_sta` — smooth transition assumption (Ren et al. 2008), Eq. (4.12)–(4.13), with
  Ren's assignment of the two laws by default and the thesis's printed (swapped) one as an option.

References
----------
Ren L, Jones RK, Howard D (2008). Whole body inverse dynamics over a complete gait cycle based
only on measured kinematics. J Biomech 41:2750–2759. doi:10.1016/j.jbiomech.2008.06.001
OpenSimRT (mitkof6/OpenSimRT), ``OpenSimRT/RealTime/src/GRFMPrediction.cpp``: Ren's STA with the
bump law ("anteriorForceTransition", t_p = T_ds/3 of the whole double support) for the fore–aft
force and ``exp(−(2t/T_ds)³)`` for the other components.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from gaitlib.kinetics.inverse_dynamics import IDAResult, foot_com_positions
from gaitlib.motion.coordinates import Motion
from gaitlib.kinetics.wrench import Wrench
from gaitlib.motion.events import Phase

__all__ = [
    "share_methods",
    "STA_K1",
    "STA_K2",
    "STA_LAWS",
    "share_cfp_one_plate",
    "share_cfp_two_plates",
    "share_sta",
    "sta_bump_law",
    "sta_decay_law",
    "sta_shape_functions",
    "SharingResult",
    "share_trial",
]


def _ramp(t_s: np.ndarray, t_h: float, t_t: float) -> np.ndarray:
    if not t_t > t_h:
        raise ValueError(f"double support must have t_t > t_h (got {t_h}, {t_t})")
    return np.clip((t_s - t_h) / (t_t - t_h), 0.0, 1.0)


def share_cfp_two_plates(
    total: Wrench, plate_trailing: Wrench, plate_leading: Wrench, t_s: np.ndarray, t_h: float, t_t: float
) -> tuple[Wrench, Wrench]:
    """Corrected force plates with both plates, Eq. (4.8).

    With ε = G̃ − G_FP1 − G_FP2 (all about the moment point of ``total``, the ground projection
    of the lumbar joint in the thesis),

    ``G1(t) = G_FP1(t) + (t_t − t)/(t_t − t_h) ε(t)``,  ``G2(t) = G_FP2(t) + (t − t_h)/(t_t − t_h) ε(t)``,

    so ``G1 + G2 = G̃`` at every instant and the correction moves from the trailing foot
    (heel strike of the leading foot) to the leading foot (toe off of the trailing foot).

    Returns
    -------
    trailing, leading : Wrench
        About the moment point of ``total``.
    """
    eps = total - plate_trailing - plate_leading
    s = _ramp(np.asarray(t_s, dtype=float), t_h, t_t)
    trailing = plate_trailing.at(total.point_m) + eps.scaled(1.0 - s)
    leading = plate_leading.at(total.point_m) + eps.scaled(s)
    return trailing, leading


def share_cfp_one_plate(
    total: Wrench, plate: Wrench, t_s: np.ndarray, t_h: float, t_t: float, *, plate_foot: str = "trailing"
) -> tuple[Wrench, Wrench]:
    """Corrected force plates when only one foot is on a plate, Eq. (4.9)–(4.11).

    The plate foot's wrench is its plate plus the residual ε = G̃ − G_FP taken at the end of
    the double support where that foot alone carries the body (Eq. 4.9), faded linearly to
    zero towards the other end (Eq. 4.10); the other foot gets the rest, G2 = G̃ − G1
    (Eq. 4.11), so the sum is always consistent with the IDA. The plate foot's wrench is then
    continuous with its single-support wrench G̃, as the thesis requires. (The printed
    Eq. 4.10 evaluates ε at t_h while Eq. 4.9 defines it at the toe-off t_t, and its weight
    vanishes where continuity is claimed; we implement the reading that satisfies the stated
    continuity: weight 1 and ε taken at the single-support end.)

    Parameters
    ----------
    plate_foot : {"trailing", "leading"}
        Which foot stands on the plate. For the trailing foot the residual is taken at
        ``t_h`` (it is in single support just before); for the leading foot at ``t_t``
        (single support just after), faded in from ``t_h``.

    Returns
    -------
    trailing, leading : Wrench
        About the moment point of ``total``.
    """
    t_s = np.asarray(t_s, dtype=float)
    s = _ramp(t_s, t_h, t_t)
    eps = total - plate
    if plate_foot == "trailing":
        k = int(np.argmin(np.abs(t_s - t_h)))
        weight = 1.0 - s
    elif plate_foot == "leading":
        k = int(np.argmin(np.abs(t_s - t_t)))
        weight = s
    else:
        raise ValueError(f"plate_foot must be 'trailing' or 'leading', not {plate_foot!r}")
    eps_k = Wrench(np.broadcast_to(eps.force_N[k], eps.force_N.shape) * weight[:, None],
                   np.broadcast_to(eps.moment_Nm[k], eps.moment_Nm.shape) * weight[:, None], eps.point_m)
    on_plate = plate.at(total.point_m) + eps_k
    other = total - on_plate
    return (on_plate, other) if plate_foot == "trailing" else (other, on_plate)


#: Constants of the STA shape function, Eq. (4.12): k1 = e^(4/9), k2 = ½ k1 e^(−16/9).
STA_K1 = float(np.exp(4.0 / 9.0))
STA_K2 = float(0.5 * STA_K1 * np.exp(-16.0 / 9.0))

#: The two assignments of the STA laws to the six wrench components (Fx, Fy, Fz, Mx, My, Mz).
#: ``"ren"``: the propulsive "bump" law for the fore–aft force only and the cubic exponential
#: for the other five (Ren, Jones & Howard 2008, as implemented in OpenSimRT and reproduced by
#: later users of the method); ``"as_printed"``: the thesis's Eq. (4.12) as printed, which gives
#: the cubic exponential to the fore–aft force and the bump law to the other five.
STA_LAWS = ("ren", "as_printed")


def sta_bump_law(t_since_h_s: np.ndarray, half_double_support_s: float) -> np.ndarray:
    """The propulsive transition law ``k1 exp(−((t − t_p)/T)²) − k2 t/T``, t_p = 2T/3 (Eq. 4.12).

    Equals 1 at t = 0 and 0 at t = 2T; rises to ≈ 1.47 at t ≈ 0.62 T before it decays (the
    trailing foot's push-off peak of the fore–aft force). ``t`` (n,) in s, T in s; returns (n,).
    """
    t = np.asarray(t_since_h_s, dtype=float)
    T = float(half_double_support_s)
    return STA_K1 * np.exp(-(((t - 2.0 * T / 3.0) / T) ** 2)) - STA_K2 * t / T


def sta_decay_law(t_since_h_s: np.ndarray, half_double_support_s: float) -> np.ndarray:
    """The monotone transition law ``exp(−(t/T)³)`` (Eq. 4.12): 1 at t = 0, e⁻⁸ ≈ 3·10⁻⁴ at t = 2T.

    ``t`` (n,) in s, T in s; returns (n,).
    """
    t = np.asarray(t_since_h_s, dtype=float)
    return np.exp(-((t / float(half_double_support_s)) ** 3))


def sta_shape_functions(t_since_h_s: np.ndarray, half_double_support_s: float, *, law: str = "ren") -> np.ndarray:
    """Shape functions of the smooth transition assumption, Eq. (4.12).

    Parameters
    ----------
    t_since_h_s : ndarray, shape (n,)
        Time since the heel strike of the leading foot (0 … 2 T_hds), s.
    half_double_support_s : float
        T_hds, half the double-support duration, s.
    law : {"ren", "as_printed"}
        Which law goes to which component (see :data:`STA_LAWS`). ``"ren"`` (default): the
        bump law :func:`sta_bump_law` for the fore–aft force (column 0) and
        :func:`sta_decay_law` for the other five. ``"as_printed"``: the thesis's Eq. (4.12)
        as printed, the two swapped.

    Returns
    -------
    ndarray, shape (n, 6)
        Multipliers of the trailing foot's wrench at the heel strike, columns (Fx, Fy, Fz, Mx, My, Mz).
    """
    if law not in STA_LAWS:
        raise ValueError(f"unknown STA law assignment {law!r}; use one of {STA_LAWS}")
    bump = sta_bump_law(t_since_h_s, half_double_support_s)
    decay = sta_decay_law(t_since_h_s, half_double_support_s)
    first, rest = (bump, decay) if law == "ren" else (decay, bump)
    return np.column_stack([first, np.repeat(rest[:, None], 5, axis=1)])


def share_sta(
    total: Wrench, trailing_com_m: np.ndarray, t_s: np.ndarray, t_h: float, t_t: float, *, law: str = "ren"
) -> tuple[Wrench, Wrench]:
    """Smooth transition assumption, Eq. (4.12)–(4.13).

    The trailing foot's wrench, expressed at the trailing foot's centre of mass (as the thesis
    notes, so that the moments decay sensibly), starts at the whole IDA wrench at ``t_h`` and
    decays component-wise by the shape functions; the leading foot gets the rest.

    Parameters
    ----------
    total : Wrench
        IDA total wrench over the frames ``t_s``.
    trailing_com_m : ndarray, shape (n, 3)
        Centre of mass of the trailing foot.
    law : {"ren", "as_printed"}
        Assignment of the two laws to the components (:func:`sta_shape_functions`).

    Returns
    -------
    trailing, leading : Wrench
        About the moment point of ``total``.
    """
    t_s = np.asarray(t_s, dtype=float)
    if not t_t > t_h:
        raise ValueError(f"double support must have t_t > t_h (got {t_h}, {t_t})")
    at_com = total.at(trailing_com_m)
    k = int(np.argmin(np.abs(t_s - t_h)))
    f = sta_shape_functions(np.clip(t_s - t_h, 0.0, None), 0.5 * (t_t - t_h), law=law)
    g = at_com.vector[k] * f
    trailing = Wrench(g[:, :3], g[:, 3:], np.asarray(trailing_com_m, dtype=float)).at(total.point_m)
    return trailing, total - trailing


@dataclass(frozen=True)
class SharingResult:
    """Foot wrenches over the whole motion for one sharing method.

    ``feet[side]`` is a :class:`Wrench` (n, 3) about the ground projection of J1. A swinging
    foot has a zero wrench; frames outside the phases, and double supports this method could
    not share (listed in ``skipped`` with the reason), are NaN. ``shared`` lists the double
    supports that were shared.
    """

    method: str
    feet: dict[str, Wrench]
    shared: tuple[Phase, ...]
    skipped: tuple[tuple[Phase, str], ...]


def share_trial(
    ida: IDAResult,
    motion: Motion,
    model: pin.Model,
    plates: dict[str, Wrench],
    phases: Sequence[Phase],
    *,
    method: str,
    excluded: Sequence[tuple[float, float]] = (),
    keep_plate: str = "trailing",
) -> SharingResult:
    """Share G̃ between the feet over the whole motion.

    Parameters
    ----------
    ida : IDAResult
    motion : Motion
    model : pin.Model
        Needed for the foot COM (STA).
    plates : dict
        ``{"left": Wrench, "right": Wrench}``: the plate under each foot at ``motion.t_s``.
    phases : sequence of Phase
    method : {"cfp", "cfp1", "sta", "sta_as_printed"}
        ``sta`` uses Ren et al.'s assignment of the STA laws, ``sta_as_printed`` the thesis's
        printed Eq. (4.12) (laws swapped; see :func:`gaitlib.kinetics.sharing.sta_shape_functions`).
        ``cfp1`` keeps only the ``keep_plate`` foot's plate in each double support (the
        other is withheld) and uses Eq. (4.9)–(4.11).
    excluded : sequence of (t0, t1)
        Time intervals where the plates are not trustworthy (a foot across both plates);
        double supports overlapping them are skipped (NaN) for the plate-based methods.

    Returns
    -------
    SharingResult
    """
    if method not in ("cfp", "cfp1", "sta", "sta_as_printed"):
        raise ValueError(f"unknown sharing method {method!r}; use 'cfp', 'cfp1', 'sta' or 'sta_as_printed'")
    is_sta = method.startswith("sta")
    t = motion.t_s
    point = ida.ground_point_m
    total = ida.total.at(point)
    n = len(t)
    nan = np.full((n, 3), np.nan)
    feet = {s: Wrench(nan.copy(), nan.copy(), point) for s in ("left", "right")}
    shared, skipped = [], []
    com = {s: foot_com_positions(model, motion.q, s) for s in ("left", "right")} if is_sta else {}
    for ph in phases:
        idx = np.flatnonzero((t >= ph.start_s) & (t <= ph.end_s))
        if idx.size == 0:
            continue
        if ph.kind == "single":
            swing = "left" if ph.stance == "right" else "right"
            feet[ph.stance].force_N[idx] = total.force_N[idx]
            feet[ph.stance].moment_Nm[idx] = total.moment_Nm[idx]
            feet[swing].force_N[idx] = 0.0
            feet[swing].moment_Nm[idx] = 0.0
            continue
        bad = [iv for iv in excluded if iv[0] < ph.end_s and iv[1] > ph.start_s]
        if not is_sta and bad:
            skipped.append((ph, "a plate carries both feet"))
            continue
        tot = total.select(idx)
        tt = t[idx]
        if method == "cfp":
            tr, ld = share_cfp_two_plates(tot, plates[ph.trailing].select(idx), plates[ph.leading].select(idx),
                                          tt, ph.start_s, ph.end_s)
        elif method == "cfp1":
            foot = ph.trailing if keep_plate == "trailing" else ph.leading
            tr, ld = share_cfp_one_plate(tot, plates[foot].select(idx), tt, ph.start_s, ph.end_s,
                                         plate_foot=keep_plate)
        else:
            tr, ld = share_sta(tot, com[ph.trailing][idx], tt, ph.start_s, ph.end_s,
                               law="as_printed" if method == "sta_as_printed" else "ren")
        for side, w in ((ph.trailing, tr), (ph.leading, ld)):
            w = w.at(point[idx])
            feet[side].force_N[idx] = w.force_N
            feet[side].moment_Nm[idx] = w.moment_Nm
        shared.append(ph)
    return SharingResult(method=method, feet=feet, shared=tuple(shared), skipped=tuple(skipped))


def share_methods(ida: IDAResult, motion: Motion, model: pin.Model, plates: dict[str, Wrench],
                  phases: Sequence[Phase], *, methods: Sequence[str],
                  excluded: Sequence[tuple[float, float]] = ()) -> dict[str, SharingResult]:
    """:func:`share_trial` for each method, on the same motion, plates, phases and exclusions."""
    return {m: share_trial(ida, motion, model, plates, phases, method=m, excluded=excluded) for m in methods}
