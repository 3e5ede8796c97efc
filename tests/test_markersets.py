"""Marker sets as data: content (Table 3.3, trial labels), Table A.1 fixes, mirror symmetry, faults."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

import gaitlib.protocols.markersets as markersets
from gaitlib.protocols.joint_centres import evaluate_rules, joint_centres
from gaitlib.protocols.markersets import (
    FIXES,
    MarkerSet,
    MarkerSetError,
    RuleError,
    available_markersets,
    load_markerset,
)

TABLES = Path(markersets.__file__).parents[1] / "tables" / "markersets"
HBM2_LABELS = (
    "LASIS RASIS LPSIS RPSIS LLTHI LLEK LMEK LLSHA LLM LMM LHEE LMT2 LMT5 "
    "RLTHI RLEK RMEK RLSHA RLM RMM RHEE RMT2 RMT5 C7 T10 XIPH JN"
).split()


def raw(name: str) -> dict:
    return tomllib.loads((TABLES / f"{name}.toml").read_text())


def test_shipped_sets() -> None:
    assert available_markersets() == ("hbm2", "pig_full", "pig_lower", "thesis37")
    ms = load_markerset("thesis37")
    assert (len(ms.markers), len(ms.joints), len(ms.segments)) == (37, 17, 18)
    assert list(ms.markers) == [f"M{i}" for i in range(1, 38)]
    assert list(ms.joints) == [f"J{i}" for i in range(1, 18)]
    assert [s.number for s in ms.segments.values()] == list(range(1, 19))
    assert ms.references and ms.source


@pytest.mark.parametrize(
    "mid, text, segment",
    [("M1", "Right metatarsal head V", "RHF"), ("M15", "Sacrum", "P"), ("M30", "First thoracic vertebra", "T"),
     ("M32", "Top of the head", "H"), ("M37", "Left distal phalanx of the great toe", "LFF"),
     ("M11", "Left tibial tuberosity", "LS")],
)
def test_table_3_3_entries(mid: str, text: str, segment: str) -> None:
    m = load_markerset("thesis37").markers[mid]
    assert (m.description, m.segment) == (text, segment)


def test_every_thesis_marker_is_used_by_table_a1() -> None:
    ms = load_markerset("thesis37")
    assert set(ms.markers) <= ms.dependencies(ms.rules)


def test_hbm2_labels() -> None:
    ms = load_markerset("hbm2")
    assert sorted(m.label for m in ms.markers.values()) == sorted(HBM2_LABELS)
    unused = set(ms.markers) - ms.dependencies(ms.rules)
    assert unused == {"LLTHI", "RLTHI", "LLSHA", "RLSHA"}     # tracking-only markers
    assert ms.defaults() == {"lumbar_dx": -0.01, "lumbar_dz": 0.275}


def test_fix_list_nonempty_and_documented() -> None:
    assert len(FIXES) >= 3
    assert FIXES == load_markerset("thesis37").fixes
    doc = markersets.__doc__
    for fix in FIXES:
        assert fix.printed and fix.corrected and fix.reason
        assert fix.rule.split(",")[0].strip() in doc
    rules = load_markerset("thesis37").rules
    assert "J15" in rules["u_LT"] and "J14" not in rules["u_LT"] and "J15" in rules["w_LT"]
    assert rules["w_LHF"] == "unit(cross(M9 - M10, M8 - M10))"  # mirror of w_RHF (operands swapped)
    assert "- 0.393*A16*v_LHF + 0.706*A18*w_LHF" in rules["J16"]


def test_example_params_are_table_3_2() -> None:
    p = load_markerset("thesis37").example_params()
    assert p["A2"] == 0.290 and p["A11"] == 0.099 and p["A17"] == 0.073


# ---------------------------------------------------------------------------- mirror symmetry
REFLECT = np.diag([1.0, -1.0, 1.0])  # lab XZ plane


@pytest.mark.parametrize("name", ["thesis37", "hbm2", "pig_full", "pig_lower"])
def test_left_and_right_rules_are_mirror_images(name: str) -> None:
    """Reflect a marker cloud in the XZ plane and swap L/R names: every joint must come out
    reflected, every frame reflected up to the flip of its medio-lateral axis (v), so that
    left and right joint torques have the same meaning (no side's frame turned 180°)."""
    ms = load_markerset(name)
    rng = np.random.default_rng(11)
    cloud = {m: rng.normal(size=(4, 3)) for m in ms.markers}
    params = {p: float(rng.uniform(0.05, 0.3)) for p in ms.params} | {"height_m": 1.7, "mass_kg": 70.0}
    mirrored_cloud = {ms.mirrored(m): v @ REFLECT for m, v in cloud.items()}
    mirrored_params = {ms.mirrored(p): v for p, v in params.items()}
    a = joint_centres(ms, cloud, params=params)
    b = joint_centres(ms, mirrored_cloud, params=mirrored_params)
    for j in ms.joints:
        np.testing.assert_allclose(b.joint(ms.mirrored(j)), a.joint(j) @ REFLECT, atol=1e-12, err_msg=j)
    for s in ms.segments:
        d = np.einsum("nji,jk,nkl->nil", b.axes(ms.mirrored(s)), REFLECT, a.axes(s))
        np.testing.assert_allclose(d, np.broadcast_to(REFLECT, d.shape), atol=1e-12, err_msg=s)


def test_mirror_table_covers_all_sided_names() -> None:
    for name in available_markersets():
        ms = load_markerset(name)
        for s in ms.segments:
            if s[0] in "RL" and len(s) > 1:
                assert ms.mirrored(s) == {"R": "L", "L": "R"}[s[0]] + s[1:]
        labels = {m.label for m in ms.markers.values()}
        for m in ms.markers.values():
            twin = {"R": "L", "L": "R"}.get(m.label[0], "") + m.label[1:]
            if m.label[0] in "RL" and m.label[1:] != "" and twin in labels:
                other = ms.markers[ms.mirrored(m.id)]
                assert other.label[1:] == m.label[1:] and other.label[0] != m.label[0], m.id


# ---------------------------------------------------------------------------- faults
def bad(mutate) -> dict:  # noqa: ANN001
    data = copy.deepcopy(raw("hbm2"))
    mutate(data)
    return data


def test_undefined_symbol_names_rule() -> None:
    data = bad(lambda d: d["joints"]["J12"].update(expr="mid(RLEK, RMEKK)"))
    with pytest.raises(RuleError, match=r"rule 'J12'.*RMEKK") as err:
        MarkerSet.from_dict(data, source="test.toml")
    assert err.value.rule == "J12" and "test.toml" in str(err.value)


def test_cycle_names_rules() -> None:
    data = bad(lambda d: d["segments"]["RT"].update(w="unit(v_RT)"))
    with pytest.raises(RuleError, match="cycle"):
        MarkerSet.from_dict(data)


def test_forbidden_construct_names_rule() -> None:
    data = bad(lambda d: d["segments"]["RS"].update(u="open('x')"))
    with pytest.raises(RuleError, match=r"rule 'u_RS'.*unknown function"):
        MarkerSet.from_dict(data)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d["joints"]["J12"].update(segment="XX"), "joint J12 names unknown segment"),
        (lambda d: d["segments"]["RT"].update(distal=["J99"]), "segment RT names unknown joint"),
        (lambda d: d["segments"]["RT"].pop("u"), "segment RT lacks 'u'"),
        (lambda d: d["markers"]["C7"].update(label="JN"), "duplicate marker labels"),
        (lambda d: d["symmetry"].update(pairs=[["RLM", "NOPE"]]), "unknown 'NOPE'"),
        (lambda d: d["params"].update(J12={"default": 1.0}), "'J12' is both"),
    ],
)
def test_malformed_entries(mutate, match: str) -> None:  # noqa: ANN001
    with pytest.raises(MarkerSetError, match=match):
        MarkerSet.from_dict(bad(mutate))


def test_bad_file_and_name(tmp_path: Path) -> None:
    f = tmp_path / "broken.toml"
    f.write_text("[markerset\nname = 1")
    with pytest.raises(MarkerSetError, match="broken.toml"):
        load_markerset(f)
    with pytest.raises(MarkerSetError, match="available: hbm2, pig_full, pig_lower, thesis37"):
        load_markerset("nope")


def test_custom_file_roundtrip(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text((TABLES / "hbm2.toml").read_text().replace('name = "hbm2"', 'name = "mine"'))
    ms = load_markerset(f)
    assert ms.name == "mine" and ms.rules == load_markerset("hbm2").rules
    out = evaluate_rules(ms, {"LASIS": np.array([[0, 0.1, 0.0]]), "RASIS": np.array([[0, -0.1, 0.0]])},
                         outputs=["PW"])
    np.testing.assert_allclose(out["PW"], [0.2])
