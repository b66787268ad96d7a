"""``coil demo``'s closing text quotes the committed evidence: its numbers must be the ones the
generated reports hold (a regenerated report with other numbers fails here)."""

import json
import re
from pathlib import Path

from coil.cli.demo import DEMO_EVIDENCE

DOCS = Path(__file__).resolve().parents[1] / "docs" / "results"


def test_demo_text_quotes_the_claims_table():
    table = (DOCS / "reproduction.md").read_text()
    coil, sail = re.search(
        r"coil ends at W1 (\d\.\d+ ± \d\.\d+).*?sail's (\d\.\d+ ± \d\.\d+)", DEMO_EVIDENCE
    ).groups()
    row = next(line for line in table.splitlines() if "coil ends well below sail" in line)
    assert f"coil {coil} (n=3)" in row and f"sail {sail} (n=3)" in row


def test_demo_text_quotes_the_ceiling_runs():
    low, high = map(float, re.search(r"reaches (\d\.\d+)-(\d\.\d+)", DEMO_EVIDENCE).groups())
    finals = [
        json.loads(p.read_text())["final_distance"]
        for p in (DOCS / "coadaptation/cheetah-2to3/sail-demonstrator-body").glob("s*/summary.json")
    ]
    assert finals and all(low - 0.005 <= f <= high + 0.005 for f in finals)
    assert round(min(finals), 2) == low and round(max(finals), 2) == high


def test_demo_text_quotes_the_study_verdict():
    report = (DOCS / "coadaptation.md").read_text()
    coil, sail, verdict = re.search(
        r"150 000 steps.*?coil reaches W1 (\d\.\d+ ± \d\.\d+) and sail (\d\.\d+ ± \d\.\d+) "
        r"on the default body \(([a-z ]+)",
        DEMO_EVIDENCE,
    ).groups()
    row = next(line for line in report.splitlines() if "**coil ends below sail**" in line)
    assert f"coil {coil} (n=3)" in row and f"sail {sail} (n=3)" in row
    assert f"(W₁ at 150k): {verdict}" in row


def test_demo_text_quotes_the_random_search_verdict():
    report = (DOCS / "coadaptation.md").read_text()
    rs, verdict = re.search(
        r"coil-rs \(random search\) ends at W1 (\d\.\d+ ± \d\.\d+) \(BO beats random search: "
        r"([a-z ]+)",
        DEMO_EVIDENCE,
    ).groups()
    row = next(line for line in report.splitlines() if "**BO beats random search**" in line)
    assert f"coil-rs {rs} (n=3)" in row
    assert f"(W₁ at 150k): {verdict}" in row
