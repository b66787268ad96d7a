"""``coil demo``'s closing text reads the committed evidence instead of quoting it: its numbers
are the ones the generated co-adaptation report holds (a regenerated report with other numbers
changes the text), and without the report it points to it and holds no measured number."""

import re
from pathlib import Path

from coil.cli.demo import STUDY_REPORT, demo_evidence

DOCS = Path(__file__).resolve().parents[1] / "docs" / "results"
NUMBER = re.compile(r"\d+\.\d+")


def _verdicts(report: str) -> list[str]:
    return [line[2:].replace("**", "") for line in report.splitlines() if line.startswith("- **")]


def test_demo_text_reads_the_study_verdicts():
    text = demo_evidence(DOCS)
    verdicts = _verdicts((DOCS / STUDY_REPORT).read_text())
    assert len(verdicts) >= 2
    assert all(v in text for v in verdicts)
    assert "coil ends below sail (W₁ at 150k)" in text
    assert "BO beats random search (W₁ at 150k)" in text
    assert set(NUMBER.findall(text)) <= set(NUMBER.findall((DOCS / STUDY_REPORT).read_text()))


def test_demo_text_follows_a_regenerated_report(tmp_path):
    (tmp_path / STUDY_REPORT).write_text(
        "# study\n\n- **coil ends below sail** (W₁ at 150k): holds — coil 0.123 ± 0.001 (n=3).\n"
    )
    text = demo_evidence(tmp_path)
    assert "coil ends below sail (W₁ at 150k): holds — coil 0.123 ± 0.001 (n=3)." in text


def test_without_the_report_it_points_to_it(tmp_path):
    text = demo_evidence(tmp_path / "none")
    assert "docs/results/coadaptation.md" in text and "docs/results/reproduction.md" in text
    assert not NUMBER.findall(text)
