"""A run cannot be mixed up with another, nor left in a dead end.

Each test is one case that got through before: a second writer after ``rm .coil.lock``, a
resume falling back to other demonstrations, another run's checkpoint copied in, a run stopped
before its first checkpoint, a path that JSON cannot hold, a Minari name outside the datasets
root, SIGTERM. Writers run in forked children, as in ``test_run_safety``, whose workspace
(``conftest.py``'s ``ws`` and ``copy``) and helpers (``helpers.py``) these share.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pytest
from helpers import (
    EPISODE,
    TABLES,
    WALL_SUMMARY,
    Hook,
    csv_without_wall,
    episodes_of,
    one_line,
    resume,
    snapshot,
    spawn,
    train,
    wait,
    wait_for,
)

from coil.cli import main
from coil.runs.lock import live_writer


def _same_run(a: Path, b: Path) -> None:
    """Every table, the summary (wall time aside) and ``policy.pt`` equal."""
    for table in TABLES:
        assert csv_without_wall(a / f"{table}.csv") == csv_without_wall(b / f"{table}.csv")
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert {k: v for k, v in sa.items() if k not in WALL_SUMMARY} == {
        k: v for k, v in sb.items() if k not in WALL_SUMMARY
    }
    assert (a / "policy.pt").read_bytes() == (b / "policy.pt").read_bytes()


def test_a_deleted_lock_file_does_not_admit_a_second_writer(copy, capsys):
    out, go = copy / "live", copy / "go"
    writer = spawn(
        train(copy, "live"), copy / "live.log", Hook([out / "checkpoint"], 2, "pause", go)
    )
    wait_for(copy / "paused")
    try:
        (out / ".coil.lock").unlink()
        assert live_writer(out) is not None  # the directory's own lock says so
        one_line(capsys, resume(copy, "live"), f"{out} is in use", ".coil.lock was removed")
    finally:
        go.write_text("")
    assert wait(writer) == 0, (copy / "live.log").read_text()[-2000:]
    assert episodes_of(out) == list(range(1, 7))  # one writer: every row once
    _same_run(copy / "run", out)


def test_unverified_never_falls_back_to_other_demonstrations(copy, capsys):
    run = copy / "run"
    (run / "manifest.json").unlink()
    (copy / "demos.npz").rename(copy / "moved.npz")
    more = ["--steps", str(7 * EPISODE), "--unverified"]
    before = snapshot(copy)
    capsys.readouterr()
    assert main(resume(copy, "run", *more)) == 2
    lines = capsys.readouterr().err.strip().splitlines()  # --unverified's warning, the refusal
    assert "not verified (--unverified)" in lines[0] and len(lines) == 2, lines
    assert "trained on the demonstrations ../demos.npz" in lines[1] and "--demos" in lines[1]
    assert snapshot(copy) == before
    (copy / "moved.npz").rename(copy / "demos.npz")  # the named file back: it is what trains
    capsys.readouterr()
    assert main(resume(copy, "run", *more)) == 0
    assert episodes_of(run) == list(range(1, 8))
    named = json.loads((run / "config.json").read_text())["run"]["demonstrations"]
    assert named["path"] == "../demos.npz"  # config.json names the file, beside the manifest


def test_another_runs_checkpoint_is_refused_by_name(copy, capsys):
    assert main(train(copy, "other", "tiny.json", "--set", "seed=4")) == 0
    shutil.rmtree(copy / "run" / "checkpoint")
    shutil.copytree(copy / "other" / "checkpoint", copy / "run" / "checkpoint")
    other_id = json.loads((copy / "other" / "config.json").read_text()).get("run", {}).get("id")
    before = snapshot(copy)
    one_line(
        capsys,
        resume(copy, "run", "--steps", str(7 * EPISODE)),
        "run/checkpoint is not this run's checkpoint",
        f"belongs to run {other_id}",
    )
    assert snapshot(copy) == before


def test_a_checkpoint_written_under_other_settings_is_refused(copy, capsys):
    from coil.runs.manifest import Manifest

    run = copy / "run"
    config = json.loads((run / "config.json").read_text())
    config["sac"]["lr"] = 0.5  # edited, and the manifest made to agree: only the id still does
    (run / "config.json").write_text(json.dumps(config, indent=2))
    manifest = Manifest.read(run)
    manifest.record("config.json")
    manifest.write()
    more = ["--steps", str(7 * EPISODE)]
    one_line(capsys, resume(copy, "run", *more), "run/checkpoint", "under other settings")


def test_a_run_stopped_before_its_first_checkpoint_restarts_in_place(copy, capsys):
    out = copy / "early"
    status = wait(
        spawn(train(copy, "early"), copy / "early.log", Hook([out / "checkpoint"], 1, "kill"))
    )
    assert status == -signal.SIGKILL
    assert (out / "config.json").exists() and not (out / "checkpoint").exists()
    capsys.readouterr()
    assert main(resume(copy, "early")) == 0
    err = capsys.readouterr().err
    assert "has no checkpoint yet" in err and "starting it again from scratch" in err, err
    _same_run(copy / "run", out)


def test_a_start_cut_short_before_its_config_json_starts_again(copy, capsys):
    out = copy / "cut"  # a full disk or a kill between the manifest and config.json
    log = copy / "cut.log"
    assert wait(spawn(train(copy, "cut"), log, Hook([out / "config.json"], 1, "kill"))) == -9
    assert (out / "manifest.json").exists() and not (out / "config.json").exists()
    capsys.readouterr()
    assert main(train(copy, "cut")) == 0
    assert "a start cut short before its config.json" in capsys.readouterr().err
    _same_run(copy / "run", out)


def test_an_out_that_is_not_text_is_refused_before_anything_is_written(copy, capsys):
    bad = os.fsdecode(b"runs-\xff\xfe")
    before = snapshot(copy)
    argv = train(copy, "x")
    argv[argv.index("--out") + 1] = str(copy / bad)
    one_line(capsys, argv, "runs-\\xff\\xfe", "not UTF-8 text")
    assert snapshot(copy) == before


@pytest.mark.parametrize("name", ["../../escape-v0", "no version", "coil/ok"])
def test_a_minari_name_outside_minaris_rule_is_refused(copy, capsys, monkeypatch, name):
    pytest.importorskip("minari")
    pytest.importorskip("h5py")
    root = copy / "minari" / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    before = snapshot(copy)
    one_line(capsys, ["demos", "export", "demos.npz", "--minari", name], "not a Minari dataset id")
    assert {k for k in snapshot(copy) if not k.startswith("minari")} == {
        k for k in before if not k.startswith("minari")
    }
    assert not [p for p in root.rglob("*")] if root.exists() else True
    line = one_line(capsys, ["demos", "import", "coil/none-v0", "-o", "o.npz"], "no Minari dataset")
    assert "local datasets: none" in line


def test_sigterm_is_one_line_exit_143_unlocked_and_resumes_identically(copy, capsys):
    out, go = copy / "term", copy / "go"
    writer = spawn(
        train(copy, "term"), copy / "term.log", Hook([out / "checkpoint"], 3, "pause", go)
    )
    wait_for(copy / "paused")
    os.kill(writer, signal.SIGTERM)
    go.write_text("")
    assert wait(writer) == 128 + signal.SIGTERM
    lines = [line for line in (copy / "term.log").read_text().splitlines() if line.strip()]
    assert lines == ["coil train: terminated (SIGTERM)"], lines[-10:]
    assert live_writer(out) is None and not (out / ".coil.lock").exists()
    assert main(resume(copy, "term")) == 0
    _same_run(copy / "run", out)
