"""The scorecard: every thesis claim the book tests, with our number and a verdict from data.

The claims are typed, cited data (``gaitlib/tables/thesis_claims.toml``, one ``[[claim]]`` per
row, each naming the thesis table, figure or section); our numbers are read from the
chapters' ``results/<chapter>.json`` through keys ``"chapter:path/in/the/json"``. Nothing in
the scorecard is typed by hand: :func:`evaluate` computes each verdict from the claim's
``kind``:

``value``
    reproduced if ours / thesis lies within ``[1/factor, factor]`` (default factor 2: the same
    size on a different subject, lab and model), refuted otherwise;
``at_most`` / ``at_least``
    reproduced if ours ≤ factor · thesis (resp. ours ≥ thesis / factor);
``less``
    reproduced if ``ours[i] < than[i]`` for at least ``fraction`` of the pairs (a qualitative
    ordering claim);
``not_comparable``
    no verdict from data; our numbers, if any, are shown.

A claim that names a results key that does not exist raises :class:`MissingResultError`, so
a renamed or dropped result cannot silently empty a row.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from gaitlib.book.results import RESULTS_DIR

__all__ = ["KINDS", "VERDICTS", "Claim", "MissingResultError", "evaluate", "load_claims", "html_table", "text_table",
           "result_value", "scorecard", "section_link"]

CLAIMS_PATH = Path(__file__).resolve().parents[1] / "tables" / "thesis_claims.toml"
KINDS = ("value", "at_most", "at_least", "less", "not_comparable")
VERDICTS = ("reproduced", "refuted", "not_comparable")


class MissingResultError(KeyError):
    """A claim names a results key (``chapter:path``) that is not in ``results/<chapter>.json``."""


@dataclass(frozen=True)
class Claim:
    """One row of ``thesis_claims.toml`` (field meanings in the table's header)."""

    id: str
    source: str
    claim: str
    kind: str
    ours: tuple[str, ...]
    data: str
    chapter: str
    section: str
    why: str
    thesis: float | None = None
    unit: str = ""
    than: tuple[str, ...] = ()
    factor: float = 2.0
    fraction: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.id!r}: kind {self.kind!r} is not one of {KINDS}")
        if self.kind in ("value", "at_most", "at_least") and (self.thesis is None or len(self.ours) != 1):
            raise ValueError(f"claim {self.id!r}: kind {self.kind!r} needs a thesis number and exactly one key")
        if self.kind == "less" and (not self.ours or len(self.ours) != len(self.than)):
            raise ValueError(f"claim {self.id!r}: 'less' needs as many 'than' keys as 'ours' keys")
        if not self.factor >= 1.0 or not 0.0 < self.fraction <= 1.0:
            raise ValueError(f"claim {self.id!r}: factor must be ≥ 1 and fraction in (0, 1]")

    @property
    def keys(self) -> tuple[str, ...]:
        """Every results key the claim reads."""
        return self.ours + self.than


def load_claims(path: Path = CLAIMS_PATH) -> tuple[Claim, ...]:
    """The claims of ``path`` (default: the package's ``tables/thesis_claims.toml``)."""
    with Path(path).open("rb") as fh:
        rows = tomllib.load(fh)["claim"]
    claims = []
    for row in rows:
        row = dict(row)
        row["ours"] = tuple(row.get("ours", ()))
        row["than"] = tuple(row.get("than", ()))
        claims.append(Claim(**row))
    ids = [c.id for c in claims]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise ValueError(f"{path}: duplicate claim ids {dupes}")
    return tuple(claims)


def _load_results(chapters: Sequence[str], directory: Path) -> dict[str, dict]:
    out = {}
    for ch in sorted(set(chapters)):
        path = Path(directory) / f"{ch}.json"
        if not path.is_file():
            raise MissingResultError(f"no results file {path}")
        out[ch] = json.loads(path.read_text(encoding="utf-8"))
    return out


def result_value(results: Mapping[str, Mapping], key: str) -> float:
    """The number at ``"chapter:a/b/c"`` in ``results[chapter]["a"]["b"]["c"]``.

    Raises
    ------
    MissingResultError
        If the chapter or any step of the path is missing, or the value is not a number.
    """
    chapter, sep, path = key.partition(":")
    if not sep or not path:
        raise MissingResultError(f"results key {key!r} is not of the form 'chapter:path/in/json'")
    if chapter not in results:
        raise MissingResultError(f"results key {key!r}: no results of chapter {chapter!r}")
    node = results[chapter]
    for part in path.split("/"):
        if not isinstance(node, Mapping) or part not in node:
            raise MissingResultError(f"results key {key!r}: {part!r} not found in results/{chapter}.json")
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        raise MissingResultError(f"results key {key!r} is not a number ({type(node).__name__})")
    return float(node)


def section_link(chapter: str, section: str) -> str:
    """Relative link to a chapter section in the built book (``03_ida.html#the-section``), with
    the section id docutils gives the heading."""
    from docutils.nodes import make_id

    return f"{chapter}.html#{make_id(section)}"


def evaluate(claim: Claim, results: Mapping[str, Mapping]) -> dict:
    """One scorecard row: the claim, the thesis's and our numbers, the verdict and why.

    Returns
    -------
    dict
        ``{"id", "source", "claim", "thesis", "ours", "unit", "verdict", "detail", "data", "why",
        "chapter", "section", "link"}``; ``ours`` is a list of numbers (one per key of
        ``claim.ours``); ``detail`` states the test applied.
    """
    ours = [result_value(results, k) for k in claim.ours]
    than = [result_value(results, k) for k in claim.than]
    f = claim.factor
    if claim.kind == "value":
        ratio = ours[0] / claim.thesis if claim.thesis else math.inf
        ok = 1.0 / f <= ratio <= f
        detail = f"ours/thesis = {ratio:.3g} (tolerance ×{f:g})"
    elif claim.kind == "at_most":
        ok = ours[0] <= f * claim.thesis
        detail = f"ours ≤ {f:g} × thesis" if ok else f"ours > {f:g} × thesis"
    elif claim.kind == "at_least":
        ok = ours[0] >= claim.thesis / f
        detail = f"ours ≥ thesis / {f:g}" if ok else f"ours < thesis / {f:g}"
    elif claim.kind == "less":
        held = sum(a < b for a, b in zip(ours, than))
        ok = held >= claim.fraction * len(ours) - 1e-12
        detail = f"{held} of {len(ours)} orderings hold (needed {math.ceil(claim.fraction * len(ours) - 1e-12)})"
    else:
        ok = None
        detail = "not comparable"
    verdict = "not_comparable" if ok is None else ("reproduced" if ok else "refuted")
    return {"id": claim.id, "source": claim.source, "claim": claim.claim, "thesis": claim.thesis, "ours": ours,
            "than": than, "unit": claim.unit, "verdict": verdict, "detail": detail, "data": claim.data,
            "why": claim.why, "chapter": claim.chapter, "section": claim.section,
            "link": section_link(claim.chapter, claim.section)}


def scorecard(claims: Sequence[Claim] | None = None, *, directory: Path = RESULTS_DIR) -> dict:
    """Every claim evaluated against ``directory/*.json``.

    Returns
    -------
    dict
        ``{"n_claims", "reproduced", "refuted", "not_comparable", "rows"}`` (the layout of
        ``results/scorecard.json``).
    """
    claims = load_claims() if claims is None else tuple(claims)
    chapters = [k.partition(":")[0] for c in claims for k in c.keys]
    results = _load_results(chapters, directory)
    rows = [evaluate(c, results) for c in claims]
    counts = {v: sum(r["verdict"] == v for r in rows) for v in VERDICTS}
    return {"n_claims": len(rows), **counts, "rows": rows}


def _fmt(x: float | None) -> str:
    if x is None:
        return "—"
    return f"{x:.3g}"


def html_table(rows: Sequence[Mapping]) -> str:
    """The rows as an HTML table (claim, source, thesis, ours, verdict, why, link to the chapter
    section), for display in the book; raw HTML so that the links are left as written."""
    from html import escape

    colors = {"reproduced": "#1a7f37", "refuted": "#cf222e", "not_comparable": "#6e7781"}
    head = "".join(f"<th>{h}</th>" for h in ("claim", "thesis source", "thesis", "ours", "verdict", "why", "where"))
    out = ['<table class="scorecard">', f"<thead><tr>{head}</tr></thead>", "<tbody>"]
    for r in rows:
        ours = ", ".join(_fmt(x) for x in r["ours"]) or "—"
        if r["than"]:
            ours = "; ".join(f"{_fmt(a)} &lt; {_fmt(b)}" for a, b in zip(r["ours"], r["than"]))
        else:
            ours = escape(ours)
        unit = f" {escape(r['unit'])}" if r["unit"] and r["thesis"] is not None else ""
        verdict = (f'<b style="color:{colors[r["verdict"]]}">{r["verdict"].replace("_", " ")}</b>'
                   f"<br><small>{escape(r['detail'])}</small>")
        cells = (escape(r["claim"]), escape(r["source"]), _fmt(r["thesis"]) + unit,
                 f"{ours}<br><small>{escape(r['data'])}</small>", verdict, escape(r["why"]),
                 f'<a href="{escape(r["link"])}">{escape(r["chapter"])}</a>')
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def text_table(rows: Sequence[Mapping]) -> str:
    """The rows as fixed-width text (id, thesis, ours, verdict), for the chapter's printed,
    regression-checked output."""
    from gaitlib.core.formatting import format_table

    return format_table([{"id": r["id"], "thesis": _fmt(r["thesis"]),
                          "ours": ", ".join(_fmt(x) for x in r["ours"]) if not r["than"] else r["detail"].split(" (")[0],
                          "verdict": r["verdict"]} for r in rows])


INTRO_BEGIN = "<!-- scorecard table: generated by `python -m gaitlib.book.scorecard --intro book/intro.md`; do not edit -->"
INTRO_END = "<!-- end of generated scorecard table -->"


def intro_table(sc: Mapping) -> str:
    """The scorecard as a captioned MyST ``list-table`` for the book's introduction: one row
    per claim with the thesis's number, ours, the data and the verdict (linked to the chapter)."""
    def cell(s: str) -> str:
        return s.replace("|", "\\|").replace("\n", " ")

    lines = [INTRO_BEGIN,
             f"```{{list-table}} Every thesis claim the book tests ({sc['n_claims']}: {sc['reproduced']} reproduced, "
             f"{sc['refuted']} refuted, {sc['not_comparable']} not comparable), from results/scorecard.json",
             ":header-rows: 1", ":name: tab-intro-scorecard", ":widths: 34 10 18 24 14", "",
             "* - claim (thesis source)", "  - thesis", "  - ours", "  - data", "  - verdict"]
    for r in sc["rows"]:
        unit = f" {r['unit']}" if r["unit"] and r["thesis"] is not None else ""
        if r["than"]:  # an ordering over many pairs: how many hold (the pairs are in chapter 07)
            ours = r["detail"].split(" (")[0]
        else:
            ours = (", ".join(_fmt(x) for x in r["ours"]) or "—") + (unit if r["ours"] else "")
        chapter = r["chapter"]
        lines += [f"* - {cell(r['claim'])} ({cell(r['source'])})", f"  - {_fmt(r['thesis'])}{unit}",
                  f"  - {cell(ours)}", f"  - {cell(r['data'])}",
                  f"  - [{r['verdict'].replace('_', ' ')}](../notebooks/{chapter}.ipynb)"]
    lines += ["```", INTRO_END]
    return "\n".join(lines)


def update_intro(path: Path, sc: Mapping | None = None) -> bool:
    """Replace the generated block of ``path`` (between :data:`INTRO_BEGIN` and
    :data:`INTRO_END`) with :func:`intro_table` of ``sc`` (default: the stored
    ``results/scorecard.json``). Returns whether the file changed."""
    from gaitlib.book.results import read_results

    sc = read_results("scorecard") if sc is None else sc
    text = Path(path).read_text(encoding="utf-8")
    if INTRO_BEGIN not in text or INTRO_END not in text:
        raise ValueError(f"{path}: no generated scorecard block ({INTRO_BEGIN!r} … {INTRO_END!r})")
    head, rest = text.split(INTRO_BEGIN, 1)
    tail = rest.split(INTRO_END, 1)[1]
    new = head + intro_table(sc) + tail
    Path(path).write_text(new, encoding="utf-8")
    return new != text


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(prog="python -m gaitlib.book.scorecard")
    ap.add_argument("--intro", type=Path, required=True, help="book/intro.md: refresh its generated scorecard table")
    print("changed" if update_intro(ap.parse_args().intro) else "unchanged")
