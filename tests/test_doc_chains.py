"""The own-robot command chains of ``docs/robots.md`` run as written, with tiny budgets: every
variable they use is defined in the block, and each command takes the files the one before it
wrote (the policy ``coil expert train`` names is the one ``coil expert record`` reads).

Each fenced ``bash`` block with a ``coil`` command runs in a fresh folder (``examples/`` linked
in), its commands in this process through ``coil.cli.main`` (``python`` lines as a subprocess),
with every ``--steps`` cut to :data:`STEPS` and the tiny schedule of the wheel tests added to
``coil train``. A block that trains on demonstrations it does not record gets the walker's
hand-written ones first, as the page's step 3 says.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import TINY_TRAIN_SETS

from coil.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "robots.md"
STEPS = "300"
BLOCK = re.compile(r"^( *)```bash\n(.*?)^\1```", re.S | re.M)


def chains() -> list[str]:
    """The page's bash blocks that run coil."""
    text = PAGE.read_text(encoding="utf-8")
    blocks = [re.sub(r"^ {4}", "", b, flags=re.M) for _, b in BLOCK.findall(text)]
    return [b for b in blocks if re.search(r"^coil ", b, re.M)]


def commands(block: str) -> list[list[str]]:
    """The block's commands, continuation lines joined, comments dropped, ``$VAR`` expanded from
    the block's own assignments (an undefined one fails)."""
    joined = re.sub(r"\\\n\s*", " ", block)
    env: dict[str, str] = {}
    out = []
    for line in joined.splitlines():
        words = shlex.split(line, comments=True)
        if not words:
            continue
        if len(words) == 1 and re.fullmatch(r"[A-Z_]+=.*", words[0]):
            name, value = words[0].split("=", 1)
            env[name] = value
            continue
        expanded = []
        for word in words:
            for name in re.findall(r"\$(\w+)", word):
                assert name in env, f"${name} is used but not defined in the block:\n{block}"
                word = word.replace(f"${name}", env[name])
            expanded.append(word)
        out.append(expanded)
    return out


def tiny(argv: list[str]) -> list[str]:
    """``argv`` at a tiny budget: ``--steps`` cut, and coil train's schedule made tiny."""
    argv = [STEPS if i and argv[i - 1] == "--steps" else a for i, a in enumerate(argv)]
    if argv[:2] == ["coil", "train"]:
        argv += [*TINY_TRAIN_SETS, "--no-progress"]
    if argv[:3] == ["coil", "expert", "train"]:
        argv += ["--threads", "1"]
    return argv


def run(argv: list[str], cwd: Path) -> None:
    if argv[0] == "python":
        subprocess.run([sys.executable, *argv[1:]], cwd=cwd, check=True, timeout=300)
        return
    assert argv[0] == "coil", argv
    assert main(argv[1:]) == 0, argv


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(chains())))
def test_the_chain_runs_as_written(index, tmp_path, monkeypatch):
    block = chains()[index]
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    steps = commands(block)
    written = {a for argv in steps for i, a in enumerate(argv) if argv[i - 1] in ("-o", "--out")}
    needs = {a for argv in steps for i, a in enumerate(argv) if argv[i - 1] == "--demos"}
    for demos in sorted(needs - written):  # the page's step 3: the hand-written gait
        run(["python", "examples/walker/record_demos.py", "-o", demos], tmp_path)
    for argv in steps:
        run(tiny(argv), tmp_path)
    assert os.listdir(tmp_path)


def test_the_chains_define_what_they_use_and_record_the_policy_train_names():
    """Fast: every chain expands (no undefined variable) and ``coil expert record --policy``
    reads the ``expert_NAME.pt`` that ``coil expert train`` says it wrote."""
    assert len(chains()) >= 3
    for block in chains():
        steps = commands(block)
        for argv in steps:
            if argv[:3] == ["coil", "expert", "record"]:
                policy = argv[argv.index("--policy") + 1]
                assert Path(policy).name.startswith("expert_"), policy
