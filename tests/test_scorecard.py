"""gaitlib.book.scorecard: the claims table is complete and cited, every results key it names exists,
verdicts follow their rules, and results/scorecard.json is rebuilt from the other results."""

import json
import re
from pathlib import Path

import pytest

from gaitlib.book import scorecard as S
from gaitlib.book.results import RESULTS_DIR, read_results
from gaitlib.core.formatting import rounded

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


@pytest.fixture(scope="module")
def claims():
    return S.load_claims()


def test_every_claim_key_exists_in_the_committed_results(claims):
    """Fails if a claim row references a results key that no chapter writes."""
    chapters = {k.partition(":")[0] for c in claims for k in c.keys}
    results = {ch: read_results(ch) for ch in chapters}
    missing = []
    for c in claims:
        for k in c.keys:
            try:
                S.result_value(results, k)
            except S.MissingResultError as e:
                missing.append(f"{c.id}: {e}")
    assert not missing, "\n".join(missing)


def test_claims_are_cited_and_link_to_existing_sections(claims):
    """Every row names its thesis source and a chapter section that exists as a heading."""
    assert len(claims) >= 30
    headings: dict[str, set[str]] = {}
    for c in claims:
        assert c.source and c.why and c.claim, c.id
        if c.chapter not in headings:
            nb = json.loads((NOTEBOOKS / f"{c.chapter}.ipynb").read_text(encoding="utf-8"))
            text = "".join("".join(cell["source"]) + "\n" for cell in nb["cells"] if cell["cell_type"] == "markdown")
            headings[c.chapter] = {m.strip() for m in re.findall(r"^#+\s+(.*)$", text, flags=re.M)}
        assert c.section in headings[c.chapter], f"{c.id}: no section {c.section!r} in {c.chapter}"


def test_missing_key_raises():
    results = {"ida": {"a": {"b": 1.0}}}
    assert S.result_value(results, "ida:a/b") == 1.0
    for bad in ("ida:a/c", "fdyn:a/b", "ida", "ida:a"):
        with pytest.raises(S.MissingResultError):
            S.result_value(results, bad)


def _claim(**kw):
    base = dict(id="x", source="Table 0", claim="c", kind="value", ours=("t:v",), data="d", chapter="03_ida",
                section="s", why="w", thesis=10.0)
    base.update(kw)
    return S.Claim(**base)


@pytest.mark.parametrize("kind, thesis, value, factor, verdict", [
    ("value", 10.0, 19.0, 2.0, "reproduced"), ("value", 10.0, 21.0, 2.0, "refuted"),
    ("value", 10.0, 4.9, 2.0, "refuted"), ("at_most", 10.0, 10.0, 1.0, "reproduced"),
    ("at_most", 10.0, 10.5, 1.0, "refuted"), ("at_least", 0.8, 0.5, 1.0, "refuted"),
    ("at_least", 0.8, 0.9, 1.0, "reproduced"), ("not_comparable", None, 1.0, 2.0, "not_comparable"),
])
def test_verdict_rules(kind, thesis, value, factor, verdict):
    row = S.evaluate(_claim(kind=kind, thesis=thesis, factor=factor), {"t": {"v": value}})
    assert row["verdict"] == verdict


def test_less_rule_counts_pairs():
    res = {"t": {"a": 1.0, "b": 2.0, "c": 3.0}}
    c = _claim(kind="less", thesis=None, ours=("t:a", "t:c"), than=("t:b", "t:b"), fraction=0.5)
    assert S.evaluate(c, res)["verdict"] == "reproduced"
    c = _claim(kind="less", thesis=None, ours=("t:a", "t:c"), than=("t:b", "t:b"))
    assert S.evaluate(c, res)["verdict"] == "refuted"
    with pytest.raises(ValueError, match="than"):
        _claim(kind="less", thesis=None, ours=("t:a",), than=())
    with pytest.raises(ValueError, match="kind"):
        _claim(kind="guess")


def test_section_link_uses_the_docutils_id():
    assert S.section_link("03_ida", "Peer comparison with Plug-in-Gait") == "03_ida.html#peer-comparison-with-plug-in-gait"


def test_scorecard_json_is_rebuilt_from_results():
    sc = rounded(S.scorecard(directory=RESULTS_DIR))
    committed = read_results("scorecard")
    assert committed == sc
    assert sc["n_claims"] == sc["reproduced"] + sc["refuted"] + sc["not_comparable"]


def test_intro_table_is_generated_from_the_stored_scorecard(tmp_path):
    """book/intro.md carries the scorecard as generated from results/scorecard.json; a stale
    copy (or a hand edit) fails here. Refresh: python -m gaitlib.book.scorecard --intro book/intro.md"""
    intro = Path(__file__).resolve().parents[1] / "book" / "intro.md"
    sc = read_results("scorecard")
    table = S.intro_table(sc)
    assert table in intro.read_text(encoding="utf-8")
    assert sum(line.startswith("* - ") for line in table.splitlines()) == sc["n_claims"] + 1  # + header
    stale = tmp_path / "intro.md"
    stale.write_text(intro.read_text(encoding="utf-8").replace("[reproduced]", "[refuted]", 1), encoding="utf-8")
    assert S.update_intro(stale, sc)  # the edit is found and undone
    assert not S.update_intro(stale, sc)
    assert stale.read_text(encoding="utf-8") == intro.read_text(encoding="utf-8")
