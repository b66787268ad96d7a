"""Shared helpers for tests that need tiny finished runs (plots, videos, sweeps), and for the
tests that install coil into a fresh venv (the wheel, the dependency floors).

What more than one test module needs lives here (fixtures in ``conftest.py``): no test module
imports another (``tests/test_test_layout.py``). ``tiny_config`` and ``EPISODE`` are the one
schedule every test's "tiny run" means.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

import gymnasium as gym
import numpy as np

from coil.cli import main
from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.demos.recorder import record
from coil.envs import register_envs
from coil.io import sha256_file
from coil.runs.manifest import record_run_files
from coil.tasks import METHODS
from coil.train.loop import CoImitation

register_envs()  # the coil/... ids used by gym.make below

ROOT = Path(__file__).resolve().parents[1]

#: ``coil train --set`` arguments for a run of a couple of hundred steps that still passes every
#: stage (warm-ups, BO, evaluation, checkpoints): the wheel and the dependency-floor tests.
TINY_TRAIN = {
    "schedule.max_episode_steps": 40, "schedule.random_action_steps": 40,
    "schedule.rewarder_warmup_steps": 80, "schedule.morphology_warmup_steps": 120,
    "schedule.episodes_per_morphology": 1, "schedule.eval_every_episodes": 3,
    "schedule.eval_episodes": 1, "schedule.checkpoint_every_episodes": 1,
    "sac.batch_size": 32, "sac.hidden_sizes": "16,16", "rewarder.batch_size": 32,
    "sail.hidden": "[16, 16]", "prior.pretrain_steps": 80, "prior.vae_epochs": 2,
    "prior.inverse_epochs": 1, "bo.num_restarts": 2, "bo.raw_samples": 16, "bo.maxiter": 20,
}  # fmt: skip
TINY_TRAIN_SETS = [arg for key, value in TINY_TRAIN.items() for arg in ("--set", f"{key}={value}")]


def record_gait_demos(path: Path) -> Path:
    """Demonstrations of a 2-segment cheetah driven by a fixed open-loop gait (3 short
    episodes), the ``gait_demos`` fixture."""
    env = gym.make("coil/Cheetah2-v0", max_episode_steps=EPISODE)
    phase = {"t": 0}

    def gait(obs):
        phase["t"] += 1
        return np.sin(0.3 * phase["t"] + np.arange(4))

    record(env, gait, episodes=3, seed=0).save(path)
    return path


def tiny_run(run_dir: Path, method: str, seed: int, demos: Path, steps: int | None = None) -> dict:
    """A finished tiny run of ``method`` in ``run_dir``; returns its summary."""
    config = tiny_config(method) if steps is None else tiny_config(method, steps)
    config = config.replace(seed=seed)
    return CoImitation(config, run_dir, Demonstrations.load(demos), progress=False).run()


def run_clean(argv: list[str], cwd: Path, timeout: float = 600) -> str:
    """Run ``argv`` outside this venv (no PYTHONPATH, no VIRTUAL_ENV), so a fresh venv sees only
    what was installed into it; fails with the output's tail, returns stdout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{argv[:3]}: {out.stdout[-4000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def build_wheel(tmp_path: Path) -> Path:
    """Build coil's wheel from a copy of the sources, so the build leaves nothing in the
    checkout."""
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "coil", src / "coil", ignore=ignore)
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    wheels = tmp_path / "wheels"
    run_clean([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
               str(src), "-w", str(wheels)], cwd=tmp_path)  # fmt: skip
    (wheel,) = wheels.glob("*.whl")
    return wheel


def fresh_venv(venv: Path) -> Path:
    """An empty venv (no pip: this venv's pip installs into it with ``--python``); returns its
    python."""
    run_clean([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=venv.parent)
    return venv / "bin" / "python"


def one_line(capsys, argv: list[str], *fragments: str) -> str:
    """``coil argv`` in this process: status 2, exactly one stderr line (no blank ones either)
    holding ``fragments``, of a readable length."""
    capsys.readouterr()
    status = main(argv)
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    assert status == 2 and len(lines) == 1, err
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert len(lines[0]) <= 1100, len(lines[0])
    return lines[0]


# ------------------------------------------------------------------ tiny runs
EPISODE = 40


def tiny_config(method: str, steps: int = 6 * EPISODE) -> RunConfig:
    config = RunConfig(task="cheetah-2to3", method=method, seed=3)
    overrides = {
        "schedule.total_steps": steps,
        "schedule.max_episode_steps": EPISODE,
        "schedule.random_action_steps": EPISODE,
        "schedule.rewarder_warmup_steps": 2 * EPISODE,
        "schedule.morphology_warmup_steps": 3 * EPISODE,
        "schedule.episodes_per_morphology": 1,
        "schedule.eval_every_episodes": 3,
        "schedule.eval_episodes": 1,
        "schedule.checkpoint_every_episodes": 1,
        "sac.batch_size": 32,
        "sac.hidden_sizes": "16,16",
        "rewarder.batch_size": 32,
        "prior.pretrain_steps": 80,
        "prior.vae_epochs": 2,
        "prior.inverse_epochs": 1,
    }
    rewarder, optimizer = METHODS[method].rewarder, METHODS[method].optimizer
    if rewarder == "pwil":
        overrides["pwil.episode_length"] = EPISODE
    else:
        overrides[f"{rewarder}.hidden"] = "[16, 16]"
    if optimizer == "bo":
        overrides.update({"bo.num_restarts": 2, "bo.raw_samples": 16, "bo.maxiter": 20})
    if optimizer == "qfunction":
        overrides.update(
            {"qfunction.n_particles": 8, "qfunction.n_iters": 4, "qfunction.epsilon_steps": 100}
        )
    return config.with_overrides(overrides)


def read_rows(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


# Wall-clock quantities, the only things a resumed run may differ in.
WALL_COLUMNS = {"steps_per_s"}


WALL_SUMMARY = {"wall_s", "section_s"}  # wall-clock figures: differ between equal runs


def train_cmd(demo_file: Path, config_file: Path, out: Path, method: str, resume: bool = False):
    cmd = [sys.executable, "-m", "coil.cli", "train", "--no-progress"]
    if resume:
        return [*cmd, "--resume", str(out), "--demos", str(demo_file)]
    return [
        *cmd,
        "--config",
        str(config_file),
        "--task",
        "cheetah-2to3",
        "--method",
        method,
        "--seed",
        "3",
        "--demos",
        str(demo_file),
        "--out",
        str(out),
    ]


def csv_without_wall(path: Path) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in WALL_COLUMNS} for r in read_rows(path)]


def tensorboard_scalars(directory: Path) -> dict[tuple[str, int], float]:
    """Every scalar as TensorBoard shows it: files in the order they were started, and a run's
    purge marker (written on resume) discards the older files' events from its step on."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.util.tensor_util import make_ndarray

    def events(path: Path) -> list:
        out = []
        try:
            for event in EventFileLoader(str(path)).Load():
                out.append(event)
        except Exception:  # a record cut off by SIGKILL ends that file
            pass
        return out

    files = [events(p) for p in directory.glob("events.out.tfevents.*")]
    files.sort(key=lambda evs: evs[0].wall_time if evs else 0.0)
    scalars: dict[tuple[str, int], float] = {}
    for file in files:
        for event in file:
            if event.HasField("session_log") and event.session_log.status == 1:  # START
                scalars = {k: v for k, v in scalars.items() if k[1] < event.step}
            for value in event.summary.value:
                if value.metadata.plugin_data.plugin_name == "hparams":
                    continue  # the run's hyper-parameters, not a scalar (tests/test_plots.py)
                if not any(w in value.tag for w in WALL_COLUMNS):
                    number = (
                        float(make_ndarray(value.tensor))
                        if value.HasField("tensor")
                        else value.simple_value
                    )
                    scalars[(value.tag, event.step)] = number
    return scalars


def assert_same_tree(a, b, where: str) -> None:
    """Nested dicts / lists of tensors, arrays and plain values, compared exactly."""
    import torch

    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            assert_same_tree(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same_tree(x, y, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b, where


def assert_same_outputs(full: Path, cut: Path, n_episodes: int) -> None:
    episodes = csv_without_wall(cut / "episodes.csv")
    assert [int(r["episode"]) for r in episodes] == list(range(1, n_episodes + 1)), (
        "lost or duplicated episodes"
    )
    for name in ("episodes", "morphologies", "evaluations", "losses"):
        a = csv_without_wall(full / f"{name}.csv")
        assert a, name
        assert a == csv_without_wall(cut / f"{name}.csv"), name
    for name in ("final_morphology.json", "config.json"):
        a, b = (json.loads((d / name).read_text()) for d in (full, cut))
        if name == "config.json":  # each run has its own id; the settings and demos are equal
            a, b = ({**c, "run": {**c["run"], "id": None}} for c in (a, b))
        assert a == b, name
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (full, cut))
    assert {k: v for k, v in sa.items() if k not in WALL_SUMMARY} == {
        k: v for k, v in sb.items() if k not in WALL_SUMMARY
    }
    import torch

    assert_same_tree(
        torch.load(full / "policy.pt", weights_only=True),
        torch.load(cut / "policy.pt", weights_only=True),
        "policy.pt",
    )
    # ... and its bytes: serialisation depends on the values only (coil.io.canonical)
    assert (full / "policy.pt").read_bytes() == (cut / "policy.pt").read_bytes(), "policy.pt"


def kill_after_checkpoint(proc, run_dir, episodes: int, timeout_s: float) -> None:
    """SIGKILL ``proc`` once ``run_dir`` holds a checkpoint of at least ``episodes`` episodes
    (or after ``timeout_s``)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        state = run_dir / "checkpoint" / "state.json"
        if state.exists():
            try:
                done = json.loads(state.read_text())["loop"]["episodes"]
            except (json.JSONDecodeError, KeyError):
                done = 0  # caught mid-write
            if done >= episodes:
                break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()


# ---------------------------------------- runs driven and killed in forked children
TABLES = ("episodes", "morphologies", "evaluations", "losses")


SAFETY_METHOD = "gail+random"  # adapts the body, no pre-training: the cheapest run with every table


def safety_config(episodes: int):
    config = tiny_config("gail", steps=episodes * EPISODE).with_overrides({"method": SAFETY_METHOD})
    return config.replace(seed=3)


class Hook:
    """An audit hook that acts once at the ``nth`` write of a file named in ``names`` (paths):
    ``kill`` (a rewrite starts: a truncating open is carried out, then SIGKILL; a rename onto
    the file: SIGKILL before it), ``append`` (half a row is appended, then SIGKILL) or ``pause``
    (before a rename onto it: write ``paused`` and wait for ``go``)."""

    def __init__(self, names: list[Path], nth: int, action: str, marker: Path | None = None):
        self.names = {os.path.abspath(n) for n in names}
        self.nth, self.action, self.marker = nth, action, marker
        self.count, self.busy, self.done = 0, False, False

    def __call__(self, event: str, args: tuple) -> None:
        if self.busy or self.done or event not in ("open", "os.rename"):
            return
        self.busy = True
        try:
            self._see(event, args)
        finally:
            self.busy = False

    def _see(self, event: str, args: tuple) -> None:
        if event == "os.rename":
            path, how = os.fspath(args[1]), "rename"
        else:
            path, mode, flags = args
            if not isinstance(path, str | bytes | os.PathLike):
                return
            path, flags = os.fspath(path), flags or 0
            if (mode and "a" in mode) or flags & os.O_APPEND:
                how = "append"
            elif (mode and "w" in mode) or flags & os.O_TRUNC:
                how = "truncate"
            else:
                return
        path = os.fsdecode(path)
        if os.path.abspath(path) not in self.names:
            return
        if (self.action == "append") != (how == "append"):
            return
        self.count += 1
        if self.count < self.nth:
            return
        self.done = True
        if self.action == "pause":
            self.marker.with_name("paused").write_text(str(os.getpid()))
            while not self.marker.exists():
                time.sleep(0.02)
            return
        if how == "truncate":
            os.truncate(path, 0)  # what the open was about to do
        elif how == "append":  # a row cut short: half of the next episode's line
            last = Path(path).read_text().splitlines()[-1].split(",")
            last[0] = str(int(float(last[0])) + 1)
            line = ",".join(last)
            with open(path, "a") as f:
                f.write(line[: len(line) // 2])
        os.kill(os.getpid(), signal.SIGKILL)


def spawn(argv: list[str], log: Path, hook: Hook | None = None) -> int:
    """``coil argv`` in a forked child (stdout and stderr into ``log``); returns its pid."""
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        status = 99
        try:
            fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            sys.stdout = sys.stderr = open(fd, "w", buffering=1, closefd=False)  # noqa: SIM115
            if hook is not None:
                sys.addaudithook(hook)
            status = main(argv)
        except BaseException:
            traceback.print_exc()
        finally:
            sys.stderr.flush()
            os._exit(status)
    return pid


def wait(pid: int, timeout: float = 300) -> int:
    """The child's exit status (``-9``: SIGKILLed)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.02)
    os.kill(pid, signal.SIGKILL)
    raise AssertionError(f"child {pid} did not end in {timeout} s")


def wait_for(path: Path, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


def snapshot(root: Path) -> dict[str, str]:
    """Every entry under ``root``: a file's sha256, a link's target, a folder's mark."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            path = Path(dirpath, name)
            key = str(path.relative_to(root))
            if path.is_symlink():
                out[key] = "-> " + os.readlink(path)
            elif path.is_dir():
                out[key] = "dir"
            else:
                out[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def train(root: Path, out: str, config: str = "tiny.json", *extra: str) -> list[str]:
    return [
        "train",
        "--config",
        str(root / config),
        "--demos",
        str(root / "demos.npz"),
        "--out",
        str(root / out),
        "--no-progress",
        *extra,
    ]


def resume(root: Path, out: str, *extra: str) -> list[str]:
    return ["train", "--resume", str(root / out), "--no-progress", *extra]


def episodes_of(run: Path) -> list[int]:
    return [int(r["episode"]) for r in csv_without_wall(run / "episodes.csv")]


# ------------------------------------------------------------ hand-made run folders
DEFAULT_2TO3 = {
    "bthigh": 0.145,
    "bshin": 0.15,
    "bfoot": 0.094,
    "fthigh": 0.133,
    "fshin": 0.106,
    "ffoot": 0.07,
}


DEFAULT_3TO2 = {"bthigh": 0.145, "bfoot": 0.094, "fthigh": 0.133, "ffoot": 0.07}


def fake_run(
    path: Path,
    task: str,
    method: str,
    seed: int,
    curve,
    body=None,
    every: int = 20_000,
    summary_extra: dict | None = None,
) -> Path:
    """A finished run directory as a run leaves it (config, summary, CSVs), built by hand:
    evaluations every ``every`` steps (20k, 40k, 60k, ...) with distances ``curve`` (the last
    is the final); ``summary_extra`` adds keys to its summary.json."""
    body = dict(body or (DEFAULT_2TO3 if task == "cheetah-2to3" else DEFAULT_3TO2))
    path.mkdir(parents=True)
    RunConfig(task=task, method=method, seed=seed).save(path / "config.json")
    names = list(body)
    rows = ["episode,steps,distance_mean,distance_std,distance_stacked,baseline,"]
    rows[0] += ",".join(f"xi_{n}" for n in names)
    for k, d in enumerate(curve):
        xi = ",".join(str(body[n]) for n in names)
        rows.append(f"{20 * (k + 1)},{every * (k + 1)},{d},0.01,{d},0.088,{xi}")
    (path / "evaluations.csv").write_text("\n".join(rows) + "\n")
    morph = ["episode,steps,index,y," + ",".join(f"xi_{n}" for n in names)]
    for k in range(3):
        xi = ",".join(str(body[n] * (1 + 0.1 * k)) for n in names)
        morph.append(f"{5 * (k + 1)},{5000 * (k + 1)},{k + 1},{1.0 - 0.1 * k},{xi}")
    (path / "morphologies.csv").write_text("\n".join(morph) + "\n")
    (path / "episodes.csv").write_text("episode,steps,distance\n1,1000,1.0\n")
    summary = {
        "task": task,
        "method": method,
        "seed": seed,
        "steps": 60_000,
        "episodes": 60,
        "morphologies": 3,
        "best_morphology": body,
        "final_distance": float(curve[-1]),
        "demonstrations_baseline": 0.088,
        "ground": "euclidean",
        "position_features": "norm",
        "wall_s": 2100.0 + seed,
        **(summary_extra or {}),
    }
    (path / "summary.json").write_text(json.dumps(summary))
    record_run_files(path, {n: sha256_file(path / n) for n in ("config.json", "summary.json")})
    final = float(curve[-1])

    def scored(xi: dict[str, float], w1: float) -> dict:
        return {"xi": xi, "W1": {"distance_stacked": w1}, "W2sq": {"distance_stacked": w1**2}}

    bodies = {"default": scored(body, final)}
    if method == "coil":  # BO's bodies: the tried one scores the final distance, box worse
        bodies = {"box": scored(body, final + 0.2),
                  "tried": {**scored(body, final), "index": 3, "y": 0.8},
                  "default": scored(body, final + 0.1)}  # fmt: skip
    recommendation = {
        "summary_sha256": sha256_file(path / "summary.json"),
        "observations": 3,
        "baseline": {"W1": 0.088, "W2sq": 0.012},
        "reported": "tried" if method == "coil" else "default",
        "bodies": bodies,
    }
    (path / "recommendation.json").write_text(json.dumps(recommendation))
    return path


# ------------------------------------------------------------------ MJCF models
MODEL_FIELDS = [
    "body_mass",
    "body_inertia",
    "body_pos",
    "body_quat",
    "body_ipos",
    "geom_size",
    "geom_pos",
    "geom_quat",
    "geom_friction",
    "jnt_range",
    "jnt_pos",
    "qpos0",
    "dof_damping",
    "dof_armature",
    "actuator_gear",
    "actuator_ctrlrange",
    "dof_invweight0",
]
