"""Every bad input and damaged file is refused by the ``coil`` command with one clear line.

Each case drives ``coil.cli.main(argv)`` in-process and checks: exit status 2, exactly one line
on stderr naming the file, setting or option, and that no file outside the run's own new files
changed (sha256 of every file and the set of directories, before and after). One tiny run
(2 episodes of 40 steps, SAIL, 16-unit networks) is trained once for the module and copied
into each test that damages it.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from coil.cli import main
from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import register_envs
from coil.runs.manifest import Manifest

register_envs()  # the coil/... ids used by gym.make below

EPISODE = 40
TINY = {
    "task": "cheetah-2to3",
    "method": "sail",
    "seed": 3,
    "replay_capacity": 1000,
    "schedule": {
        "total_steps": 2 * EPISODE,
        "max_episode_steps": EPISODE,
        "random_action_steps": EPISODE,
        "rewarder_warmup_steps": EPISODE,
        "morphology_warmup_steps": 2 * EPISODE,
        "episodes_per_morphology": 1,
        "eval_every_episodes": 2,
        "eval_episodes": 1,
        "checkpoint_every_episodes": 1,
    },
    "sac": {"batch_size": 32, "hidden_sizes": [16, 16]},
    "rewarder": {"batch_size": 32, "extra": {"hidden": [16, 16]}},
    "prior": {"pretrain_steps": 80, "vae_epochs": 2, "inverse_epochs": 1},
}


# --------------------------------------------------------------------------------- helpers
def snapshot(root: Path) -> dict[str, str]:
    """sha256 of every file under ``root`` and a marker for every directory."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root) + "/"] = "dir"
        for f in filenames:
            path = os.path.join(dirpath, f)
            out[os.path.relpath(path, root)] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return out


def changed(before: dict[str, str], after: dict[str, str], allowed: tuple[str, ...] = ()):
    """Paths removed, altered or added, except additions under ``allowed`` prefixes."""
    out = [p for p in before if after.get(p) != before[p]]
    out += [p for p in after if p not in before and not p.startswith(allowed)]
    return out


def refused(capsys, root: Path, argv: list[str], *fragments: str, allowed=()) -> str:
    """Run ``coil argv``; assert status 2, one stderr line holding ``fragments``, no change."""
    capsys.readouterr()
    before = snapshot(root)
    status = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("coil "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert changed(before, snapshot(root), allowed) == []
    return lines[0]


def flip_bit(path: Path, at: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * at)] ^= 0x10
    path.write_bytes(bytes(data))


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _gait_demos(path: Path) -> Path:
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=EPISODE)
    t = {"t": 0}

    def gait(obs):
        t["t"] += 1
        return np.sin(0.3 * t["t"] + np.arange(4))

    record(env, gait, episodes=3, seed=0).save(path)
    return path


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """demos.npz, tiny.json and a finished tiny run ``run`` (with checkpoint and manifest)."""
    root = tmp_path_factory.mktemp("cli_errors")
    _gait_demos(root / "demos.npz")
    (root / "tiny.json").write_text(json.dumps(TINY))
    argv = ["train", "--config", str(root / "tiny.json"), "--demos", str(root / "demos.npz")]
    assert main([*argv, "--out", str(root / "run"), "--no-progress"]) == 0
    return root


@pytest.fixture
def ws(workspace, tmp_path, monkeypatch) -> Path:
    """A private copy of the workspace (the run's manifest still names the module's demos)."""
    shutil.copytree(workspace, tmp_path / "ws")
    monkeypatch.chdir(tmp_path / "ws")
    return tmp_path / "ws"


def _train(ws: Path, out: str, *extra: str) -> list[str]:
    return [
        "train",
        "--config",
        str(ws / "tiny.json"),
        "--demos",
        str(ws / "demos.npz"),
        "--out",
        str(ws / out),
        "--no-progress",
        *extra,
    ]


def _resume(ws: Path, *extra: str) -> list[str]:
    return ["train", "--resume", str(ws / "run"), "--no-progress", *extra]


# --------------------------------------------------------------------------------- nothing lost
def test_demo_with_a_bad_argument_deletes_nothing(ws, capsys):
    (ws / "run" / "notes.txt").write_text("my notes\n")
    refused(capsys, ws, ["demo", "--out", "run", "--method", "bogus"], "unknown method 'bogus'")
    refused(capsys, ws, ["demo", "--out", "run", "--steps", "0"], "--steps", "≥ 1")
    refused(capsys, ws, ["demo", "--out", "run"], "--out run", "not a coil demo")
    assert (ws / "run" / "notes.txt").read_text() == "my notes\n"


def test_demo_replaces_only_a_previous_demos_own_files(ws, capsys):
    from coil.cli.demo import _clear_previous_demo, demo_config

    old = ws / "olddemo"
    (old / "checkpoint").mkdir(parents=True)
    demo_config(500, "sail", 2).save(old / "config.json")
    (old / "episodes.csv").write_text("episode\n")
    (old / "notes.txt").write_text("keep me\n")
    _clear_previous_demo(old)
    assert sorted(p.name for p in old.iterdir()) == ["notes.txt"]


def test_a_second_train_into_the_same_out_is_refused(ws, capsys):
    refused(capsys, ws, _train(ws, "run"), f"--out {ws / 'run'} already holds a run", "--resume")


def test_an_unwritable_out_is_refused_before_anything_is_written(ws, capsys):
    (ws / "afile").write_text("x")
    refused(capsys, ws, _train(ws, "afile/run"), "afile is a file, not a directory")
    refused(capsys, ws, _train(ws, "afile"), "afile is a file")
    if os.geteuid() != 0:  # root may write anywhere
        (ws / "locked").mkdir()
        (ws / "locked").chmod(0o500)
        try:
            refused(capsys, ws, _train(ws, "locked/run"), "not writable")
        finally:
            (ws / "locked").chmod(0o700)


def test_a_full_disk_during_a_checkpoint_is_one_line(ws, capsys, monkeypatch):
    import coil.io

    real = tempfile.mkstemp

    def full_for_replay(dir=None, prefix="", suffix=""):
        fd, path = real(dir=dir, prefix=prefix, suffix=suffix)
        if "replay.npz" in prefix:
            os.close(fd)
            fd = os.open("/dev/full", os.O_WRONLY)  # every write: ENOSPC
        return fd, path

    monkeypatch.setattr(coil.io.tempfile, "mkstemp", full_for_replay)
    line = refused(
        capsys, ws, _train(ws, "full"), "no space left writing", "replay.npz", allowed=("full",)
    )
    assert os.strerror(errno.ENOSPC) in line
    assert not list((ws / "full").glob("checkpoint/*")), "a partial checkpoint was swapped in"


# --------------------------------------------------------------------------------- damaged files
def test_a_bit_flipped_policy_is_refused_by_evaluate(ws, capsys):
    flip_bit(ws / "run" / "policy.pt")
    refused(capsys, ws, ["evaluate", "run", "--episodes", "1"], "policy.pt", "sha256", "damaged")


@pytest.mark.parametrize("name", ["agent.pt", "rewarder.pt", "replay.npz", "state.json"])
def test_a_damaged_checkpoint_file_is_refused_by_resume(ws, capsys, name):
    path = ws / "run" / "checkpoint" / name
    (flip_bit if name.endswith(".pt") else truncate)(path)
    refused(capsys, ws, _resume(ws, "--steps", "120"), f"checkpoint/{name}", "sha256")


@pytest.mark.parametrize("name", ["agent.pt", "replay.npz", "state.json"])
def test_a_truncated_checkpoint_without_checksums_names_the_file(ws, capsys, name):
    (ws / "run" / "checkpoint" / "manifest.json").unlink()  # as an older coil wrote it
    truncate(ws / "run" / "checkpoint" / name)
    # without checksums the checkpoint is refused as a whole ...
    refused(capsys, ws, _resume(ws, "--steps", "120"), "checkpoint/manifest.json", "--unverified")
    # ... and with --unverified, read with a warning: the damaged file is named
    before = snapshot(ws)
    assert main(_resume(ws, "--steps", "120", "--unverified")) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert "not verified (--unverified)" in lines[0]  # the one warning: no checksums to check
    assert len(lines) == 2 and f"checkpoint/{name}" in lines[1], lines
    assert changed(before, snapshot(ws)) == []


def test_a_changed_config_json_is_refused(ws, capsys):
    config = json.loads((ws / "run" / "config.json").read_text())
    config["sac"]["lr"] = 0.1
    (ws / "run" / "config.json").write_text(json.dumps(config))
    refused(capsys, ws, _resume(ws), "config.json", "sha256")
    refused(capsys, ws, ["evaluate", "run"], "config.json", "sha256")


def test_a_bit_flipped_cached_prior_is_rebuilt_with_a_notice(ws, capsys):
    entries = sorted((ws / ".cache").glob("*.pt"))
    assert entries, "the SAIL run did not cache its prior"
    for entry in entries:
        flip_bit(entry)
    capsys.readouterr()
    assert main(_train(ws, "again")) == 0
    notices = [line for line in capsys.readouterr().err.splitlines() if "cache" in line]
    assert len(notices) == len(entries)
    assert all("rebuilding cache entry" in n and "damaged" in n for n in notices)
    for entry in entries:  # rebuilt: the recorded checksum holds again
        recorded = entry.with_suffix(".sha256").read_text().split()[0]
        assert hashlib.sha256(entry.read_bytes()).hexdigest() == recorded


# --------------------------------------------------------------------------------- demonstrations
def _move_demos(ws: Path) -> Path:
    """Point the copied run at its own copy of the demonstrations."""
    path = ws / "mydemos.npz"
    shutil.copy(ws / "demos.npz", path)
    manifest = Manifest.read(ws / "run")  # rewritten by coil: its own checksum holds
    manifest.data["demonstrations"]["path"] = str(path)
    manifest.data["demonstrations"]["absolute_path"] = str(path)  # where it was recorded
    manifest.write()
    return path


def test_evaluate_uses_the_recorded_demonstrations(ws, capsys):
    capsys.readouterr()
    assert main(["evaluate", "run", "--episodes", "1"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    summary = json.loads((ws / "run" / "summary.json").read_text())
    assert report["baseline"] == pytest.approx(summary["demonstrations_baseline"])


def test_changed_or_missing_demonstrations_are_refused(ws, capsys):
    path = _move_demos(ws)
    demos = Demonstrations.load(path)
    other = Demonstrations([e * 1.01 for e in demos.episodes], demos.feature_names, demos.dt)
    other.save(path)
    refused(capsys, ws, _resume(ws, "--steps", "120"), "mydemos.npz changed since")
    refused(capsys, ws, ["evaluate", "run"], "mydemos.npz changed since")
    refused(
        capsys, ws, _resume(ws, "--demos", str(path)), f"--demos {path} is not the demonstrations"
    )
    path.unlink()
    refused(capsys, ws, ["evaluate", "run"], "mydemos.npz, which no longer exists", "--demos")


def test_a_garbled_demonstrations_file_is_one_line(ws, capsys):
    bad = ws / "garbled.npz"
    bad.write_bytes(b"PK\x03\x04" + os.urandom(300))
    refused(capsys, ws, _train(ws, "new", "--demos", str(bad)), "garbled.npz", "not a readable")
    meta = ws / "meta.npz"
    np.savez(meta, metadata=np.array("[1, 2]"), episode_000=np.zeros((3, 2)))
    refused(capsys, ws, _train(ws, "new", "--demos", str(meta)), "meta.npz", "JSON object")


# --------------------------------------------------------------------------------- configuration
def _config(ws: Path, argv: list[str]):
    from coil.cli import build_parser
    from coil.cli.settings import build_config

    args = build_parser().parse_args(argv)
    return build_config(args, getattr(args, "method", None) or getattr(args, "rewarder", None))


def test_config_file_beats_defaults_and_typed_options_beat_the_file(ws):
    (ws / "c.json").write_text(json.dumps({"task": "cheetah-3to2", "method": "sail", "seed": 7}))
    config = _config(ws, ["train", "--config", "c.json"])
    assert (config.task, config.method, config.seed) == ("cheetah-3to2", "sail", 7)
    config = _config(ws, ["train", "--config", "c.json", "--seed", "0", "--method", "gail"])
    assert (config.task, config.method, config.seed) == ("cheetah-3to2", "gail", 0)
    config = _config(ws, ["train", "--config", "tiny.json", "--steps", "120"])
    assert config.schedule.total_steps == 120 and config.sac.batch_size == 32
    assert _config(ws, ["imitate", "--config", "c.json"]).method == "sail"


@pytest.mark.parametrize(
    ("content", "fragments"),
    [
        ({"method": "nonsense"}, ["unknown method 'nonsense'"]),
        ({"task": "cheetah-9to1"}, ["unknown task 'cheetah-9to1'"]),
        ({"schedule": {"total_steps": 0}}, ["c.json", "schedule.total_steps = 0", "≥ 1"]),
        ({"sac": {"batch_size": -4}}, ["c.json", "sac.batch_size = -4"]),
        ([1, 2], ["c.json", "JSON object"]),
        ({"optimizer": {"bogus": 1}}, ["optimizer.bogus", "valid: beta"]),
    ],
)
def test_bad_config_files_are_refused(ws, capsys, content, fragments):
    (ws / "c.json").write_text(json.dumps(content))
    refused(capsys, ws, ["train", "--config", "c.json", "--out", "new"], *fragments)


def test_imitate_refuses_a_config_of_an_adapting_method(ws, capsys):
    (ws / "c.json").write_text(json.dumps({"method": "coil"}))
    refused(capsys, ws, ["imitate", "--config", "c.json"], "adapts the morphology")


@pytest.mark.parametrize(
    "extra",
    [
        ["--set", "sac.lr=1"],
        ["--task", "cheetah-3to2"],
        ["--method", "gail"],
        ["--method", "bogus"],
        ["--seed", "0"],
        ["--config", "tiny.json"],
        ["--out", "elsewhere"],
    ],
)
def test_resume_refuses_options_it_would_not_apply(ws, capsys, extra):
    line = refused(capsys, ws, _resume(ws, *extra), "does not apply", extra[0])
    assert "--steps and --device may be given" in line


def test_resume_of_imitate_refuses_rewarder(ws, capsys):
    argv = ["imitate", "--resume", "run", "--rewarder", "gail"]
    refused(capsys, ws, argv, "does not apply --rewarder")


@pytest.mark.parametrize(
    ("argv", "fragments"),
    [
        (["train", "--steps", "0"], ["argument --steps: 0 is not allowed"]),
        (["train", "--steps", "-10"], ["argument --steps: -10"]),
        (["train", "--seed", "-1"], ["argument --seed: -1 is not allowed"]),
        (["train", "--set", "schedule.total_steps=0"], ["schedule.total_steps = 0"]),
        (["train", "--set", "schedule.total_steps=-5"], ["schedule.total_steps = -5"]),
        (
            ["train", "--set", "schedule.checkpoint_every_episodes=0"],
            ["schedule.checkpoint_every_episodes = 0", "≥ 1"],
        ),
        (["train", "--set", "schedule.eval_every_episodes=0"], ["eval_every_episodes = 0"]),
        (["train", "--set", "schedule.eval_episodes=0"], ["schedule.eval_episodes = 0"]),
        (["train", "--set", "sac.batch_size=0"], ["sac.batch_size = 0"]),
        (["train", "--set", "rewarder.batch_size=-1"], ["rewarder.batch_size = -1"]),
        (["train", "--set", "seed=-1"], ["seed = -1"]),
        (["train", "--set", "sac.hidden_sizes=0,4"], ["sac.hidden_sizes"]),
        (["train", "--set", "device=tpu"], ["device = 'tpu' is not a device"]),
        (["train", "--device", "tpu"], ["--device tpu is not a device"]),
        (["train", "--set", "nope=1"], ["unknown configuration key 'nope'"]),
        (["train", "--set", "sac.batch_size"], ["--set expects key=value"]),
        (["train", "--method", "magic"], ["unknown method 'magic'"]),
        (["rollout", "--steps", "0"], ["argument --steps: 0"]),
        (["evaluate", "run", "--episodes", "0"], ["argument --episodes: 0"]),
        (["evaluate", "nowhere"], ["nowhere is not a run directory"]),
        (
            ["expert", "record", "--body", "cheetah2", "--policy", "run", "-o", "x.npz"],
            ["run is a directory"],
        ),
        (
            ["expert", "record", "--body", "cheetah2", "--policy", "tiny.json", "-o", "x.npz"],
            ["tiny.json: not a .pt file"],
        ),
        (["train", "--config", "absent.json"], ["absent.json"]),
    ],
)
def test_bad_settings_and_options_are_one_line(ws, capsys, argv, fragments):
    refused(capsys, ws, argv, *fragments)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_one_line(ws, capsys):
    refused(capsys, ws, ["train", "--device", "cuda"], "--device cuda", "CUDA is not available")
    refused(capsys, ws, _resume(ws, "--device", "cuda"), "--device cuda", "not available")


# --------------------------------------------------------------------------------- reporting
def test_debug_shows_the_traceback_of_an_expected_failure(ws, capsys, monkeypatch):
    monkeypatch.setenv("COIL_DEBUG", "1")
    assert main(["train", "--set", "sac.batch_size=0"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().splitlines()[-1].startswith("coil train: error:")
    monkeypatch.delenv("COIL_DEBUG")
    assert main(["--debug", "train", "--set", "sac.batch_size=0"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_an_unexpected_exception_keeps_its_traceback_and_says_it_is_a_bug(capsys, monkeypatch):
    import coil.cli.train as cli

    def broken(args, method):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cli, "build_config", broken)
    assert main(["train"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err and "a bug in coil" in err


def test_manifest_of_the_finished_run_verifies(workspace):
    run = workspace / "run"
    manifest = Manifest.read(run)
    assert set(manifest.verify_all()) >= {"config.json", "policy.pt", "summary.json"}
    assert manifest.data["demonstrations"]["path"] == "../demos.npz"  # relative to the run
    assert len(Manifest.read(run / "checkpoint", "coil-checkpoint-manifest").verify_all()) == 4


def test_video_refuses_damaged_weights_and_bad_sizes(ws, capsys):
    flip_bit(ws / "run" / "policy.pt")
    refused(capsys, ws, ["video", "run", "--frames", "2"], "policy.pt", "sha256")
    refused(capsys, ws, ["video", "run", "--size", "100"], "--size", "multiple of 16")


def test_video_refuses_changed_demonstrations(ws, capsys):
    path = _move_demos(ws)
    demos = Demonstrations.load(path)
    Demonstrations([e[::-1] for e in demos.episodes], demos.feature_names, demos.dt).save(path)
    refused(capsys, ws, ["video", "run", "--frames", "2"], "mydemos.npz changed since")


CMU = Path(__file__).parent / "fixtures" / "cmu"  # real skeletons, first frames of trials


@pytest.mark.skipif(not (CMU / "35.asf").exists(), reason="CMU fixtures not here")
def test_a_renamed_skeleton_of_another_subject_is_refused(ws, capsys):
    shutil.copy(CMU / "35.asf", ws / "07.asf")  # subject 35's skeleton named as subject 07's
    shutil.copy(CMU / "07_01.amc", ws / "07_01.amc")
    argv = ["demos", "mocap", "--asf", "07.asf", "--amc", "07_01.amc", "-o", "walk.npz"]
    refused(capsys, ws, argv, "07.asf is not CMU subject 07's skeleton", "lfemur")


def test_plot_refuses_a_changed_summary(ws, capsys):
    summary = json.loads((ws / "run" / "summary.json").read_text())
    summary["final_distance"] = 0.001
    (ws / "run" / "summary.json").write_text(json.dumps(summary))
    refused(capsys, ws, ["plot", "run", "-o", str(ws / "fig")], "summary.json", "sha256")
