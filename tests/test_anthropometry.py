"""Tests of gaitlib.body.anthropometry against the thesis tables and hand-computed values."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gaitlib.body import anthropometry as an
from gaitlib.body.anthropometry import (
    AnthropometryError,
    Measurement,
    SegmentBSP,
    UnknownSegmentError,
    bsp_2d_from_3d,
    bsp_de_leva,
    bsp_thesis_3d,
    bsp_trial,
    compare_bsp,
    thesis_subject,
    thesis_table_3_4,
    thesis_table_3_5,
    vaughan_lower_limb,
)

TABLE_3_1_ORDER = (
    "pelvis", "torso", "neck", "head", "arm_r", "forearm_r", "hand_r", "arm_l", "forearm_l", "hand_l",
    "thigh_r", "shank_r", "hindfoot_r", "forefoot_r", "thigh_l", "shank_l", "hindfoot_l", "forefoot_l",
)  # fmt: skip


def _subject_with_mass(mass_kg: float) -> an.Subject:
    s = thesis_subject()
    return dataclasses.replace(s, measurements=(Measurement("A1", "Total body mass", mass_kg, "kg"),) + s.measurements[1:])


# --- thesis data as printed ---------------------------------------------------------------


def test_thesis_subject_table_3_2() -> None:
    s = thesis_subject()
    assert s.total_mass_kg == 85.0 and s.height_m == 1.82
    assert [m.symbol for m in s.measurements] == [f"A{i}" for i in range(1, 21)]
    assert (s["A2"], s["A3"], s["A5"], s["A13"], s["A19"]) == (0.290, 0.405, 0.490, 0.275, 0.091)
    with pytest.raises(KeyError, match="A21"):
        s["A21"]


def test_table_3_4_masses_sum_to_74_not_85() -> None:
    t = thesis_table_3_4()
    assert t.names == TABLE_3_1_ORDER
    hand_sum = 12.895 + 22.657 + 0.963 + 3.851 + 2 * (1.808 + 1.718 + 0.444) + 8.684 + 3.340 + 0.823 + 0.206 \
        + 8.446 + 3.172 + 0.818 + 0.204  # fmt: skip
    assert t.total_mass_kg == pytest.approx(hand_sum, abs=1e-12)
    assert round(t.total_mass_kg, 1) == 74.0
    assert t.total_mass_kg < thesis_subject().total_mass_kg - 10.0
    assert math.isnan(t["pelvis"].length_m) and math.isnan(t["torso"].length_m)
    np.testing.assert_allclose(t["thigh_r"].inertia_principal_kgm2, [0.10978, 0.11431, 0.02988])
    np.testing.assert_allclose(t["head"].com_local_m, [0.047, 0.0, 0.018])


def test_table_3_5_as_printed_and_its_relation_to_table_3_4() -> None:
    t5, t4 = thesis_table_3_5(), thesis_table_3_4()
    assert len(t5) == 14
    assert t5.total_mass_kg == pytest.approx(74.002, abs=1e-9)
    assert t5["trunk"].mass_kg == pytest.approx(t4["pelvis"].mass_kg + t4["torso"].mass_kg, abs=1e-12)
    assert t5["head"].mass_kg == pytest.approx(t4["neck"].mass_kg + t4["head"].mass_kg, abs=1e-12)
    assert t5["forearm_r"].mass_kg == pytest.approx(t4["forearm_r"].mass_kg + t4["hand_r"].mass_kg, abs=1e-12)
    assert t5["thigh_r"].mass_kg == pytest.approx(0.5 * (t4["thigh_r"].mass_kg + t4["thigh_l"].mass_kg), abs=1e-12)
    assert np.isnan(t5["trunk"].inertia_principal_kgm2[[0, 2]]).all()


# --- regressions ----------------------------------------------------------------------------


def test_vaughan_masses_by_hand() -> None:
    s = thesis_subject()
    leg = vaughan_lower_limb(s, side="r")
    assert leg["thigh"][0] == pytest.approx(0.1032 * 85 + 12.76 * 0.405 * 0.490**2 - 1.023, rel=1e-12)
    assert leg["calf"][0] == pytest.approx(0.0226 * 85 + 31.33 * 0.410 * 0.375**2 + 0.016, rel=1e-12)
    assert leg["foot"][0] == pytest.approx(0.0083 * 85 + 254.5 * 0.275 * 0.087 * 0.073 - 0.065, rel=1e-12)


def test_vaughan_inertias_reproduce_table_3_4_with_74_kg() -> None:
    """The printed lower-limb inertias of Table 3.4 are the Vaughan regressions at A1 = 74 kg.

    (The thigh abduction constant was back-solved from that table, so only I'_Y, I'_Z of the
    thigh are independent checks; shank and hindfoot are checked on all three axes.)
    """
    t = thesis_table_3_4()
    leg = vaughan_lower_limb(_subject_with_mass(74.0), side="r")
    tol = 0.6e-5  # half a unit of the last printed digit (1e-3 × 1e-2 kg m²)
    # thigh I'_Y: 11.428e-2 vs printed 11.431e-2 (0.03 %), I'_Z to the printed digit
    np.testing.assert_allclose(leg["thigh"][2][1:], t["thigh_r"].inertia_principal_kgm2[1:], rtol=3e-4, atol=tol)
    np.testing.assert_allclose(leg["calf"][2], t["shank_r"].inertia_principal_kgm2, atol=tol)
    np.testing.assert_allclose(leg["foot"][2], t["hindfoot_r"].inertia_principal_kgm2, atol=tol)


def test_bsp_thesis_3d_sums_to_subject_mass() -> None:
    b = bsp_thesis_3d()
    assert b.names == TABLE_3_1_ORDER
    assert b.total_mass_kg == pytest.approx(85.0, abs=1e-12)
    # legs are pure Vaughan; hindfoot + forefoot = Vaughan foot
    leg = vaughan_lower_limb(thesis_subject(), side="l")
    assert b["thigh_l"].mass_kg == pytest.approx(leg["thigh"][0])
    assert b["hindfoot_l"].mass_kg + b["forefoot_l"].mass_kg == pytest.approx(leg["foot"][0])
    # upper body keeps Winter's proportions: torso / pelvis = 0.216 / 0.281
    assert b["torso"].mass_kg / b["pelvis"].mass_kg == pytest.approx(0.216 / 0.281)
    # thigh COM 0.39 L below the hip (Vaughan), L from Table 3.4
    np.testing.assert_allclose(b["thigh_r"].com_local_m, [0, 0, -0.39 * 0.406])


def test_de_leva_fractions_sum_to_one() -> None:
    for sex, raw in (("male", 100.00), ("female", 99.99)):
        rows = an.de_leva_rows(sex)
        pct = sum(rows[r][1] for _, r in an._DE_LEVA_SEGMENTS)
        assert pct == pytest.approx(raw, abs=1e-9)
        b = bsp_de_leva(55.33, 1.720, sex=sex)
        assert len(b) == 16
        assert sum(s.mass_kg for s in b) / 55.33 == pytest.approx(1.0, abs=1e-12)
    male = bsp_de_leva(55.33, 1.720)
    assert male["thigh_r"].mass_kg == pytest.approx(0.1416 * 55.33, rel=1e-12)
    assert male["thigh_r"].length_m == pytest.approx(0.4222 * 1.720 / 1.741, rel=1e-12)
    assert male["thigh_r"].com_local_m[2] == pytest.approx(-0.4095 * male["thigh_r"].length_m)
    I = male["shank_r"].inertia_principal_kgm2
    L, m = male["shank_r"].length_m, male["shank_r"].mass_kg
    np.testing.assert_allclose(I, m * (np.array([0.255, 0.249, 0.103]) * L) ** 2)


def test_trial_hat_mass_and_total() -> None:
    b = bsp_trial(55.33, 1.720)
    assert b.names == ("pelvis", "hat", "thigh_r", "shank_r", "foot_r", "thigh_l", "shank_l", "foot_l")
    assert b.total_mass_kg == pytest.approx(55.33, abs=1e-12)
    hat_pct = 6.94 + 15.96 + 16.33 + 2 * (2.71 + 1.62 + 0.61)
    assert b["hat"].mass_kg == pytest.approx(55.33 * hat_pct / 100, rel=1e-12)


# --- merging --------------------------------------------------------------------------------


def test_merge_two_point_masses_parallel_axis() -> None:
    """Two 1 kg particles-with-inertia 1 m apart along Z: COM midway, Steiner 2·1·0.5² about X, Y."""
    a = SegmentBSP("a", 1.0, 1.0, (0, 0, 0), (0.1, 0.2, 0.3))
    b = SegmentBSP("b", 1.0, 1.0, (0, 0, 0), (0.1, 0.2, 0.3))
    m = an.merge_segments("ab", [(a, (0, 0, 0)), (b, (0, 0, 1))], length_m=1.0)
    assert m.mass_kg == 2.0
    np.testing.assert_allclose(m.com_local_m, [0, 0, 0.5])
    np.testing.assert_allclose(m.inertia_principal_kgm2, [0.2 + 0.5, 0.4 + 0.5, 0.6])


def test_2d_merge_conserves_mass_and_trunk_com_by_hand() -> None:
    t4 = thesis_table_3_4()
    b2 = bsp_2d_from_3d(t4)
    assert len(b2) == 14
    assert b2.total_mass_kg == pytest.approx(t4.total_mass_kg, abs=1e-12)
    drop = 0.275  # J1 above the hip line (Table A.1)
    mp, mt = t4["pelvis"].mass_kg, t4["torso"].mass_kg
    zp, zt = drop - 0.193, drop + 0.093  # COMs above the hip (trunk frame origin)
    z = (mp * zp + mt * zt) / (mp + mt)
    assert b2["trunk"].com_local_m[2] == pytest.approx(z, abs=1e-12)
    iyy = 0.1345 + 0.3719 + mp * (zp - z) ** 2 + mt * (zt - z) ** 2
    assert b2["trunk"].inertia_principal_kgm2[1] == pytest.approx(iyy, rel=1e-12)
    # thesis Table 3.5 = same sum with the Steiner term 100× too small (units slip)
    steiner = iyy - (0.1345 + 0.3719)
    assert thesis_table_3_5()["trunk"].inertia_principal_kgm2[1] == pytest.approx(0.1345 + 0.3719 + steiner / 100, abs=2e-6)
    # forearm + hand: COM by hand
    mf, mh = 1.718, 0.444
    assert b2["forearm_r"].com_local_m[2] == pytest.approx(-(mf * 0.113 + mh * (0.229 + 0.085)) / (mf + mh))
    assert b2["forearm_r"].length_m == pytest.approx(0.229 + 0.179)


def test_2d_merge_average_legs_matches_table_3_5_leg_masses() -> None:
    b2 = bsp_2d_from_3d(thesis_table_3_4(), average_legs=True)
    t5 = thesis_table_3_5()
    for name in ("thigh_r", "shank_l", "hindfoot_r"):
        assert b2[name].mass_kg == pytest.approx(t5[name].mass_kg, abs=1e-3)
        assert b2[name].length_m == pytest.approx(t5[name].length_m, abs=1e-3)


# --- comparison -----------------------------------------------------------------------------


def test_compare_with_itself_is_zero_and_with_table_3_4_is_reported() -> None:
    t = thesis_table_3_4()
    same = compare_bsp(t, t)
    assert same.max_rel("mass")[0] == 0.0
    assert same.max_rel("inertia")[0] == 0.0
    cmp = compare_bsp(bsp_thesis_3d(), t)
    assert len(cmp.rows) == 18
    assert cmp.mass_sum_ours_kg == pytest.approx(85.0) and cmp.mass_sum_table_kg == pytest.approx(73.999)
    rel, who = cmp.max_rel("mass")
    assert who == "pelvis" and rel == pytest.approx(bsp_thesis_3d()["pelvis"].mass_kg / 12.895 - 1)
    assert "sum" in cmp.as_text()


# --- faults ---------------------------------------------------------------------------------


def test_faults() -> None:
    with pytest.raises(AnthropometryError, match="mass_kg"):
        bsp_de_leva(0.0, 1.7)
    with pytest.raises(AnthropometryError, match="height_m"):
        bsp_de_leva(60.0, -1.7)
    with pytest.raises(AnthropometryError, match="sex"):
        bsp_de_leva(60.0, 1.7, sex="other")  # type: ignore[arg-type]
    with pytest.raises(AnthropometryError, match="mass_kg"):
        SegmentBSP("x", -1.0, 0.3, (0, 0, 0), (1, 1, 1))
    with pytest.raises(AnthropometryError, match="shape"):
        SegmentBSP("x", 1.0, 0.3, (0, 0), (1, 1, 1))
    with pytest.raises(AnthropometryError, match=">= 0"):
        SegmentBSP("x", 1.0, 0.3, (0, 0, 0), (1, -1, 1))
    with pytest.raises(UnknownSegmentError, match="tail"):
        thesis_table_3_4()["tail"]
    with pytest.raises(UnknownSegmentError, match="tail"):
        bsp_thesis_3d(lengths={"tail": 0.3})
    with pytest.raises(UnknownSegmentError):
        compare_bsp(bsp_trial(55.33, 1.72), thesis_table_3_4())
    with pytest.raises(AnthropometryError, match="side"):
        vaughan_lower_limb(thesis_subject(), side="x")  # type: ignore[arg-type]
