"""README.md is short and every number in it is a committed report's: the results table's
figures and verdicts are read back from the report each claim links to, the demo's figures from
its preset and a committed report, and the methods and tasks tables from the registries."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import coil

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
FLAT = " ".join(README.split())  # phrases across line breaks
STAT = re.compile(r"\d+\.\d+ ± \d+\.\d+")


def _hooks():
    spec = importlib.util.spec_from_file_location("coil_docs_hooks", ROOT / "docs" / "hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _results_rows() -> list[list[str]]:
    table = README.split("<!-- results-table -->\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert table[0] == "| claim | task | budget | coil | comparison | verdict |"
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in table[2:]]


def test_readme_is_at_most_250_lines_and_keeps_the_two_commands():
    lines = README.splitlines()
    assert len(lines) <= 250
    ci = (ROOT / ".ci" / "run").read_text()
    test_command = next(line for line in ci.splitlines() if line.startswith("python3 -m venv"))
    assert test_command in lines
    demo_command = test_command.replace('".[test]" && python -m pytest', ". && coil demo")
    assert lines.index(demo_command) < lines.index(test_command)


def test_every_link_in_the_readme_resolves():
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README)
    assert len(links) >= 10
    missing = [link for link in links if "://" not in link and not (ROOT / link).exists()]
    assert not missing, missing
    nav = (ROOT / "mkdocs.yml").read_text()
    pages = [link.removeprefix("docs/") for link in links if link.startswith("docs/")]
    assert all(page in nav for page in pages if page.endswith(".md")), pages


def test_every_results_row_matches_its_report():
    rows = _results_rows()
    assert len(rows) >= 5
    for claim, task, budget, coil_cell, comparison, verdict in rows:
        name, link = re.match(r"\[([^\]]+)\]\(([^)]+)\)", claim).groups()
        report = (ROOT / link).read_text(encoding="utf-8")
        numbers = STAT.findall(coil_cell) + STAT.findall(comparison)
        assert numbers, claim
        # one line of the report holds the claim, every number of the row and the verdict
        lines = [line for line in report.splitlines() if name in line]
        assert lines, f"{link} has no line with {name!r}"
        assert any(all(n in line for n in numbers) and verdict in line for line in lines), (
            f"{link}: no line with {name!r}, {numbers} and {verdict!r}"
        )
        # the methods named beside the numbers are the report's
        for label, number in re.findall(r"([\w-]+) (\d+\.\d+ ± \d+\.\d+)", comparison):
            assert any(f"{label} {number}" in line for line in lines), (claim, label)
        # the task and the budget are the report's
        short = task.strip("`").removeprefix("cheetah-")
        assert any(short in line for line in lines) or task.strip("`") in report, (claim, task)
        steps = int(budget.split()[0] + budget.split()[1])
        assert (
            f"{steps // 1000}k" in report
            or f"{steps:,}".replace(",", " ") in report
            or ("reproduction" in link and _reproduction_steps() == steps)
        ), (claim, budget)


def _reproduction_steps() -> int:
    from coil.reproduce.spec import CHEETAH

    return CHEETAH.steps


def test_the_readme_baselines_and_timings_are_the_reports():
    assert "baseline is 0.088 on `cheetah-2to3`" in FLAT
    assert "cheetah-2to3 W₁ 0.088" in (ROOT / "docs/results/reproduction.md").read_text()
    seconds = re.search(r"(\d+) s per run of this schedule", FLAT).group(1)
    bf16 = (ROOT / "docs/results/bf16/README.md").read_text()
    float32 = next(line for line in bf16.splitlines() if line.startswith("| float32 |"))
    assert float32.endswith(f"| {seconds} s |")
    config = coil.demo_config()
    steps = config.schedule.total_steps
    assert f"{steps:,}".replace(",", " ") + " steps, 6 bodies" in FLAT
    episode = config.schedule.max_episode_steps or 1000
    assert steps // (episode * config.schedule.episodes_per_morphology) == 6


def test_the_readme_budgets_are_the_studies():
    from coil.reproduce.spec import CHEETAH, COADAPTATION, PAPER

    paper = PAPER["schedule.total_steps"]
    assert paper == 1_500_000 and "The paper's budget is 1.5 M steps per run" in FLAT
    low, high = (round(100 * r.steps / paper) for r in (CHEETAH, COADAPTATION))
    assert f"these are {low}–{high} % of it" in FLAT


def test_the_methods_and_tasks_tables_are_generated_from_the_registries():
    hooks = _hooks()
    assert hooks.refresh(README) == README, (
        "README.md's generated tables differ from coil.tasks: run `python docs/hooks.py` and "
        "commit README.md"
    )
    assert "<!-- generated: methods -->" in README and "<!-- generated: tasks -->" in README


def test_readme_example_is_ten_lines_and_runs(tmp_path, monkeypatch, capsys):
    """The README's example as written, at a tiny budget: only the config line differs."""
    code = re.search(r"<!-- readme-example -->\n```python\n(.*?)```\n", README, re.S).group(1)
    assert len(code.strip().splitlines()) <= 10
    line = "config = coil.demo_config(steps=12_000)"
    assert line in code
    tiny = (
        "config = coil.demo_config(steps=300).with_overrides({"
        "'schedule.max_episode_steps': 100, 'schedule.random_action_steps': 100, "
        "'schedule.rewarder_warmup_steps': 100, 'schedule.morphology_warmup_steps': 200, "
        "'schedule.episodes_per_morphology': 1, 'schedule.eval_every_episodes': 3, "
        "'schedule.eval_episodes': 1, 'sac.batch_size': 32, 'sac.hidden_sizes': (32, 32), "
        "'rewarder.batch_size': 32, 'prior.pretrain_steps': 200, 'prior.vae_epochs': 2, "
        "'prior.inverse_epochs': 1})"
    )
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace(line, tiny), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert out.startswith("W1 ") and "bthigh" in out
    assert len([row for row in out.splitlines()[1:] if "xi_bthigh" in row]) == 3
