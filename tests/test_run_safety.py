"""Faults nobody listed (issue 27): one writer per run, no writes through links, nothing lost to a
kill at any moment of a resume, sizes checked before the work, manifests required, strict JSON.

Writers run in forked children (everything is imported once, in this process), driven by an
audit hook (:class:`Hook`) that pauses them or SIGKILLs them at a chosen write: the moment a run
file's rewrite starts (a truncating ``open`` of it — the hook truncates it, as the open would, and
kills — or the rename of its temporary over it) or an append (half a row, then the kill).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys

import numpy as np
import pytest
import torch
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
from coil.demos.format import Demonstrations
from coil.runs.manifest import Manifest

# --------------------------------------------------------------------------------- children


# --------------------------------------------------------------------------------- workspace


# --------------------------------------------------------------------------------- one writer
def test_a_second_train_into_a_live_out_is_refused_and_the_first_is_intact(copy):
    """Two trains into one --out: the second (started while the first is about to write its
    first file) refuses in one line naming the first; the first's files are whole."""
    out = copy / "both"
    go = copy / "go"
    first_names = [out / "config.json", out / "manifest.json"]
    first = spawn(train(copy, "both"), copy / "first.log", Hook(first_names, 1, "pause", go))
    wait_for(copy / "paused")
    second = spawn(train(copy, "both"), copy / "second.log")
    second_status = wait(second)
    go.write_text("")
    assert wait(first) == 0, (copy / "first.log").read_text()[-2000:]
    err = [line for line in (copy / "second.log").read_text().splitlines() if line.strip()]
    assert second_status == 2 and len(err) == 1, err
    assert f"{out} is in use" in err[0] and f"pid {first} " in err[0], err[0]
    assert episodes_of(out) == list(range(1, 7))  # every row once
    assert len(list((out / "tensorboard").glob("events.out.tfevents.*"))) == 1
    manifest = Manifest.read(out)
    assert {"config.json", "policy.pt", "summary.json"} <= set(manifest.verify_all())
    assert not (out / ".coil.lock").exists()


def test_resume_and_demo_on_a_live_run_are_refused_and_evaluate_says_it_is_unfinished(copy, capsys):
    out, go = copy / "live", copy / "go"
    hook = Hook([out / "checkpoint"], 2, "pause", go)  # live, after its first checkpoint
    writer = spawn(train(copy, "live"), copy / "live.log", hook)
    wait_for(copy / "paused")
    try:
        one_line(capsys, resume(copy, "live"), f"{out} is in use", f"pid {writer} ")
        one_line(capsys, ["demo", "--out", str(out)], f"{out} is in use", f"pid {writer} ")
        capsys.readouterr()
        assert main(["evaluate", str(out), "--episodes", "1"]) == 0
        err = capsys.readouterr().err
        assert f"{out} is unfinished" in err and f"pid {writer} " in err, err
    finally:
        go.write_text("")
    assert wait(writer) == 0, (copy / "live.log").read_text()[-2000:]
    assert episodes_of(out) == list(range(1, 7))


def test_a_stale_lock_is_taken_over_with_a_notice(copy, capsys):
    gone = subprocess.Popen(["true"])
    gone.wait()  # a pid of this host that no longer runs
    out = copy / "stale"
    out.mkdir()
    info = {"pid": gone.pid, "host": socket.gethostname(), "command": "coil", "started": "then"}
    (out / ".coil.lock").write_text(json.dumps(info))
    capsys.readouterr()
    assert main(train(copy, "stale")) == 0
    err = capsys.readouterr().err
    assert f"taking over the stale lock of {out}" in err and f"pid {gone.pid} " in err, err
    assert episodes_of(out) == list(range(1, 7))
    assert not (out / ".coil.lock").exists()


# --------------------------------------------------------------------------------- links
def test_resume_refuses_a_table_linked_outside_the_run(copy, capsys):
    victim = copy / "elsewhere" / "victim.csv"
    victim.parent.mkdir()
    victim.write_text("episode,steps\n1,2\n")
    (copy / "run" / "episodes.csv").unlink()
    (copy / "run" / "episodes.csv").symlink_to(victim)
    before = snapshot(copy)
    one_line(capsys, resume(copy, "run", "--steps", str(7 * EPISODE)), "episodes.csv", "link")
    assert snapshot(copy) == before
    assert victim.read_text() == "episode,steps\n1,2\n"


def test_a_hard_linked_table_is_copied_before_coil_appends(copy, capsys):
    other = copy / "other-name.csv"
    os.link(copy / "run" / "episodes.csv", other)
    kept = other.read_bytes()
    assert main(resume(copy, "run", "--steps", str(7 * EPISODE))) == 0
    assert other.read_bytes() == kept  # the other name kept its content
    assert episodes_of(copy / "run") == list(range(1, 8))


def test_demo_on_a_symlinked_checkpoint_leaves_the_directory_as_it_was(copy, capsys):
    from coil.config.presets import demo_config

    old = copy / "olddemo"
    old.mkdir()
    demo_config(500, "sail", 2).save(old / "config.json")
    (old / "episodes.csv").write_text("episode\n")
    (copy / "elsewhere").mkdir()
    (copy / "elsewhere" / "state.json").write_text("{}")
    (old / "checkpoint").symlink_to(copy / "elsewhere")
    (old / "losses.csv").symlink_to(copy / "elsewhere" / "state.json")
    before = snapshot(copy)
    one_line(capsys, ["demo", "--out", str(old)], "olddemo/", "symbolic link")
    assert snapshot(copy) == before


# --------------------------------------------------------------------------------- kills
KILLS = [  # (file, its nth write in that process, action): a chain of killed processes
    ("checkpoint", 4, "kill"),  # the first run, as it swaps in its 4th checkpoint
    ("episodes.csv", 1, "kill"),  # each resume, as it cuts a table back to its checkpoint
    ("morphologies.csv", 1, "kill"),
    ("evaluations.csv", 1, "kill"),
    ("losses.csv", 1, "kill"),
    ("episodes.csv", 2, "append"),  # a row cut short
    ("checkpoint.old", 1, "kill"),  # the two renames of a checkpoint swap
    ("checkpoint", 3, "kill"),
    ("policy.pt", 1, "kill"),  # the end: each file the run finishes with
    ("final_morphology.json", 1, "kill"),
    ("manifest.json", 1, "kill"),
    ("summary.json", 1, "kill"),
]


@pytest.mark.slow
def test_a_kill_at_every_rewrite_then_resume_gives_the_uninterrupted_run(copy):
    """The first run and then every resume are SIGKILLed at the next site of the chain (a
    table's rewrite starting, a row half appended, each rename of a checkpoint swap, each file
    of the finish); a last resume finishes. Every table, the summary (wall time aside), the
    final morphology and ``policy.pt`` byte for byte equal the uninterrupted run's."""
    full, cut = copy / "full", copy / "cut"
    assert wait(spawn(train(copy, "full", "long.json"), copy / "full.log")) == 0
    for i, (name, nth, action) in enumerate(KILLS):
        argv = train(copy, "cut", "long.json") if i == 0 else resume(copy, "cut")
        log = copy / f"cut-{i}.log"
        status = wait(spawn(argv, log, Hook([cut / name], nth, action)))
        assert status == -signal.SIGKILL, (name, nth, status, log.read_text()[-2000:])
    assert wait(spawn(resume(copy, "cut"), copy / "last.log")) == 0
    for table in TABLES:
        assert csv_without_wall(full / f"{table}.csv") == csv_without_wall(cut / f"{table}.csv"), (
            table
        )
    assert episodes_of(cut) == list(range(1, 9))
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (full, cut))
    assert {k: v for k, v in sa.items() if k not in WALL_SUMMARY} == {
        k: v for k, v in sb.items() if k not in WALL_SUMMARY
    }
    assert (full / "final_morphology.json").read_bytes() == (
        cut / "final_morphology.json"
    ).read_bytes()
    assert (full / "policy.pt").read_bytes() == (cut / "policy.pt").read_bytes()
    assert set(Manifest.read(cut).verify_all()) >= {"config.json", "policy.pt", "summary.json"}
    assert not [p.name for p in cut.iterdir() if p.name.endswith(".tmp")]


# --------------------------------------------------------------------------------- manifests
def test_a_deleted_run_manifest_is_refused_unless_unverified(copy, capsys, gait_demos):
    (copy / "run" / "manifest.json").unlink()
    other = copy / "other"
    assert main(train(copy, "other", "tiny.json", "--set", "seed=4")) == 0
    shutil.copy(other / "policy.pt", copy / "run" / "policy.pt")  # the wrong policy
    argv = ["evaluate", "run", "--episodes", "1", "--demos", str(gait_demos)]
    one_line(capsys, argv, "run/manifest.json is missing", "--unverified")
    capsys.readouterr()
    assert main([*argv, "--unverified"]) == 0
    err = capsys.readouterr().err
    assert "manifest.json is missing" in err and "not verified (--unverified)" in err


def test_a_deleted_checkpoint_manifest_is_refused(copy, capsys):
    (copy / "run" / "checkpoint" / "manifest.json").unlink()
    agent = copy / "run" / "checkpoint" / "agent.pt"
    state = torch.load(agent, weights_only=True)
    for net in ("actor", "critic", "critic_target"):
        state[net] = {k: torch.zeros_like(v) for k, v in state[net].items()}
    torch.save(state, agent)  # a readable agent, zeroed
    before = snapshot(copy)
    one_line(
        capsys,
        resume(copy, "run", "--steps", str(7 * EPISODE)),
        "checkpoint/manifest.json is missing",
        "--unverified",
    )
    assert snapshot(copy) == before


def test_an_edited_manifest_is_blamed_not_the_demonstrations(copy, capsys):
    manifest = json.loads((copy / "run" / "manifest.json").read_text())
    manifest["demonstrations"]["sha256"] = "0" * 64
    (copy / "run" / "manifest.json").write_text(json.dumps(manifest))
    line = one_line(capsys, ["evaluate", "run", "--episodes", "1"], "run/manifest.json", "edited")
    assert "changed since" not in line


# --------------------------------------------------------------------------------- sizes
def test_huge_demonstrations_are_refused_before_anything_is_written(copy, capsys):
    from coil.config import RunConfig
    from coil.train.problem import Problem

    names = Problem(RunConfig(task="cheetah-2to3")).phi_names  # only what the task compares
    frames = np.zeros((500_000, len(names)))
    huge = copy / "huge.npz"
    Demonstrations([frames, frames], names, 0.05).save(huge)
    before = snapshot(copy)
    one_line(
        capsys,
        train(copy, "new", "tiny.json", "--demos", str(huge)),
        "huge.npz",
        "500,000 × 500,000",
        "COIL_MAX_COST_CELLS",
    )
    assert snapshot(copy) == before


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        (["--config", "/dev/zero"], ["/dev/zero", "larger than 1024 KiB"]),
        (["--set", "sac.batch_size=1e9"], ["sac.batch_size = 1,000,000,000", "replay buffer"]),
        (["--set", "rewarder.batch_size=20000"], ["rewarder.batch_size = 20,000", "≤ 10,240"]),
        (["--set", "sac.hidden_dtype=" + "x" * 100_000_000], ["sac.hidden_dtype", "characters"]),
    ],
)
def test_sizes_and_huge_values_are_refused_in_one_short_line(copy, capsys, extra, fragments):
    before = snapshot(copy)
    argv = train(copy, "new")
    if extra[0] == "--config":
        argv[argv.index("--config") + 1] = extra[1]
    else:
        argv += extra
    one_line(capsys, argv, *fragments)
    assert snapshot(copy) == before


# --------------------------------------------------------------------------------- demonstrations
def test_demonstrations_at_another_dt_are_refused(copy, capsys):
    demos = Demonstrations.load(copy / "demos.npz")
    slow = copy / "slow.npz"
    Demonstrations(demos.episodes, demos.feature_names, 0.2, demos.provenance).save(slow)
    before = snapshot(copy)
    one_line(
        capsys,
        train(copy, "new", "tiny.json", "--demos", str(slow)),
        "slow.npz",
        "dt = 0.2 s",
        "0.05 s",
    )
    assert snapshot(copy) == before


def test_demonstrations_without_the_tasks_features_name_the_file(copy, capsys):
    demos = Demonstrations.load(copy / "demos.npz")
    keep = [n for n in demos.feature_names if "front" not in n]
    partial = copy / "partial.npz"
    demos.select(keep).save(partial)
    argv = train(copy, "new", "tiny.json", "--demos", str(partial))
    one_line(capsys, argv, "partial.npz", "lacks")


def _strict(text: str):
    def refuse(name: str):
        raise AssertionError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_a_single_episode_file_gives_strict_json(copy, capsys):
    demos = Demonstrations.load(copy / "demos.npz")
    single = copy / "single.npz"
    Demonstrations(demos.episodes[:1], demos.feature_names, demos.dt).save(single)
    assert main(train(copy, "single", "tiny.json", "--demos", str(single))) == 0
    summary = _strict((copy / "single" / "summary.json").read_text())
    assert summary["demonstrations_baseline"] is None
    assert summary["final_distance"] is not None
    capsys.readouterr()
    assert main(["evaluate", "single", "--episodes", "1"]) == 0
    report = _strict(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["baseline"] is None and report["distance_stacked"] > 0


# --------------------------------------------------------------------------------- extras
@pytest.mark.parametrize(
    ("module", "argv", "pip"),
    [
        (
            "imageio_ffmpeg",
            ["video", "run", "--frames", "2"],
            'pip install "coil-coimitation[video]"',
        ),
        (
            "ray",
            ["sweep", "--tasks", "cheetah-2to3", "--methods", "sail"],
            'pip install "coil-coimitation[ray]"',
        ),
    ],
)
def test_a_missing_extra_names_its_pip_install(copy, capsys, monkeypatch, module, argv, pip):
    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    before = snapshot(copy)
    one_line(capsys, argv, f"needs the package {module!r}", pip)
    assert snapshot(copy) == before
