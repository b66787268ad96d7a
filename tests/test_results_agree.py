"""The committed results agree with each other: the first week's one-seed run is marked
superseded and its tables and figures are gone, every per-seed triple the results page quotes
averages to the mean beside it and is the report's, the claims table says whose numbers its box
and tried columns hold, the reproduction report says which body each run reports, and the body
figures' titles say what their legends say."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
STAT = r"(\d+\.\d+) ± \d+\.\d+"


def test_the_first_one_seed_run_is_superseded_and_its_tables_are_gone():
    for name in ("results.md", "results.csv", "cheetah-2to3_distance.png",
                 "cheetah-2to3_morphology.png", "coil-2to3.mp4", "coil-2to3.gif"):  # fmt: skip
        assert not (RESULTS / name).exists(), name
    note = (RESULTS / "compare" / "README.md").read_text(encoding="utf-8")
    assert "Superseded" in note and "coadaptation.md" in note and "reproduction.md" in note


def _per_seed_triples(text: str) -> list[tuple[float, list[float]]]:
    """``(mean at the last step, [seed values])`` for each ``**... a ± s, b ± s, c ± s** (at N:
    x, y, z)`` and ``**... c ± s** (x, y, z; ...)`` the page quotes."""
    seeds = r"(\d+\.\d+), (\d+\.\d+), (\d+\.\d+)"
    patterns = (
        rf"\*\*[^*]*?{STAT}, {STAT}, {STAT}\*\* \((?:at [\d ]+: )?{seeds}[);]",
        rf"\*\*[^*]*?{STAT}\*\* \({seeds}[);]",
    )
    flat = " ".join(text.split())
    found = []
    for pattern in patterns:
        for m in re.finditer(pattern, flat):
            *_, mean, a, b, c = m.groups()
            found.append((float(mean), [float(a), float(b), float(c)]))
    return found


def _last_bodies_w1(report: str) -> dict[str, list[float]]:
    """coadaptation.md's table of the body each adaptive seed evaluates last: W₁ per method."""
    out: dict[str, list[float]] = {}
    row = re.compile(r"^\| ([\w-]+) s\d \| 150000 \|.*\| (\d\.\d+) \|$", re.M)
    for method, value in row.findall(report):
        out.setdefault(method, []).append(float(value))
    return out


def test_every_per_seed_triple_is_the_reports_and_averages_to_its_mean():
    page = (ROOT / "docs" / "results.md").read_text(encoding="utf-8")
    triples = _per_seed_triples(page)
    assert len(triples) >= 3, triples
    for mean, seeds in triples:
        assert abs(sum(seeds) / 3 - mean) <= 0.0015, (mean, seeds)
    reported = _last_bodies_w1((RESULTS / "coadaptation.md").read_text(encoding="utf-8"))
    assert {"coil", "coil-rs"} <= set(reported)
    quoted = [seeds for _, seeds in triples]
    for method in ("coil", "coil-rs"):
        assert reported[method] in quoted, (method, reported[method], quoted)


def test_the_claims_tables_box_and_tried_columns_name_their_method():
    report = (RESULTS / "reproduction.md").read_text(encoding="utf-8")
    table = report.split("| claim |", 1)[1].split("\n\n", 1)[0].splitlines()[2:]
    assert table
    for row in table:
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        for cell in cells[2:4]:  # W₁ box, W₁ tried
            if re.search(STAT, cell):
                assert re.match(r"[a-z][\w-]* \d", cell), (cells[0], cell)


def test_the_reproduction_report_says_which_body_each_run_reports():
    report = (RESULTS / "reproduction.md").read_text(encoding="utf-8")
    assert "over the box (what the run reports)" not in report
    said = re.search(r"Reported \(`summary\.json`\): ([^\n]+)", report).group(1)
    for task in ("cheetah-2to3", "cheetah-3to2"):
        for seed in range(3):
            assert said.count(f"{task} coil s{seed}") == 1, (task, seed, said)
    assert "cheetah-2to3 coil s2" in said.split("their tried body")[0].split("box body;")[-1]


def test_the_body_figures_titles_say_what_their_legends_say():
    from coil.reproduce.figures import BODIES_TITLE

    # the legend labels each line "best so far" and each dot "proposed" (coil/reproduce/figures.py)
    assert "best body so far" in BODIES_TITLE and "proposed" in BODIES_TITLE
    for report in ("coadaptation_report.py", "probes_report.py"):
        source = (ROOT / "coil" / "reproduce" / report).read_text(encoding="utf-8")
        assert "the body evaluated (lines)" not in source, report
        assert "BODIES_TITLE" in source, report
