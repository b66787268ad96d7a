"""Joint-angle (qpos) files onto a coil robot: a coil rollout written as a joint file imports
with the recording's features, resampling and differencing follow the stated rule, and every
malformed input is one line (status 2)."""

from __future__ import annotations

import csv
import math

import numpy as np
from helpers import one_line

from coil.cli import main
from coil.demos import Demonstrations
from coil.demos.qpos import import_qpos, robot_joints
from coil.demos.recorder import features_of_states, record
from coil.envs import make


def _rollout(robot: str, steps: int, smooth: bool = False) -> Demonstrations:
    env = make(robot, max_episode_steps=steps)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(0)
    clock = iter(range(10**6))

    def policy(obs: np.ndarray) -> np.ndarray:
        if smooth:  # a 1 Hz sine per joint, phases apart
            t = next(clock) * env.unwrapped.dt
            return 0.8 * np.sin(2 * np.pi * t + np.arange(len(low))) * high
        return rng.uniform(low, high)

    return record(env, policy, 1, seed=3)


def _columns(robot: str, qpos: np.ndarray, qvel: np.ndarray | None, prefix: str = "") -> dict:
    """A joint file's columns for ``robot``'s joints (``prefix``: LocoMuJoCo's ``q_``)."""
    model = make(robot).unwrapped.model
    columns = {}
    for joint in robot_joints(model):
        for i, name in enumerate(joint.columns):
            columns[prefix + name] = qpos[:, joint.qpos.start + i]
        for i, name in enumerate(joint.velocity_columns):
            if qvel is not None:
                columns[name] = qvel[:, joint.qvel.start + i]
    return columns


def _write_csv(path, columns: dict) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(list(columns))
        writer.writerows(np.column_stack(list(columns.values())).tolist())


def test_a_recorded_cheetah_rollout_as_a_joint_file_gives_the_recorded_features(tmp_path, capsys):
    demos = _rollout("cheetah3", 40)
    qpos, qvel = demos.recorded["qpos"][0], demos.recorded["qvel"][0]
    np.savez(tmp_path / "run.npz", fps=1 / demos.dt, **_columns("cheetah3", qpos, qvel))
    out = tmp_path / "imported.npz"
    argv = [
        "demos",
        "import-qpos",
        str(tmp_path / "run.npz"),
        "--robot",
        "cheetah3",
        "-o",
        str(out),
    ]
    assert main(argv) == 0
    assert "run.npz: 41 frames from 20 fps, velocities from file" in capsys.readouterr().out
    imported = Demonstrations.load(out)
    assert imported.feature_names == demos.feature_names and imported.dt == demos.dt
    np.testing.assert_array_equal(imported.episodes[0], demos.episodes[0])
    np.testing.assert_array_equal(imported.recorded["qpos"][0], qpos)
    assert imported.provenance["files"][0]["ignored_columns"] == []


def test_a_csv_with_locomujoco_names_a_joint_map_and_degrees(tmp_path):
    demos = _rollout("cheetah3", 20)
    qpos, qvel = demos.recorded["qpos"][0], demos.recorded["qvel"][0]
    columns = _columns("cheetah3", qpos, qvel, prefix="q_")
    columns["pelvis_tx"] = columns.pop("q_rootx")  # the file's name for the root's x
    columns["dq_pelvis_tx"] = columns.pop("dq_rootx")
    columns["q_arm_flexion"] = np.ones(len(qpos))  # a joint the cheetah lacks: ignored
    _write_csv(tmp_path / "run.csv", columns)
    imported = import_qpos(
        [tmp_path / "run.csv"], "cheetah3", fps=20, joint_map={"pelvis_tx": "rootx"}
    )
    np.testing.assert_array_equal(imported.episodes[0], demos.episodes[0])  # CSV: repr digits
    assert imported.provenance["files"][0]["ignored_columns"] == ["arm_flexion"]

    for name in ("q_bthigh", "dq_bthigh"):  # the back thigh in degrees
        columns[name] = np.degrees(columns[name])
    _write_csv(tmp_path / "deg.csv", columns)
    deg = import_qpos([tmp_path / "deg.csv"], "cheetah3", fps=20, joint_map={"pelvis_tx": "rootx"})
    assert not np.array_equal(deg.episodes[0], demos.episodes[0])  # read as radians: wrong
    # every hinge is converted with --degrees, so only a file all in degrees reads right
    for name in ("q_bshin", "q_bfoot", "q_fthigh", "q_fshin", "q_ffoot", "q_rooty"):
        columns[name] = np.degrees(columns[name])
        columns["d" + name] = np.degrees(columns["d" + name])
    _write_csv(tmp_path / "deg.csv", columns)
    deg = import_qpos(
        [tmp_path / "deg.csv"], "cheetah3", fps=20, joint_map={"pelvis_tx": "rootx"}, degrees=True
    )
    np.testing.assert_allclose(deg.episodes[0], demos.episodes[0], rtol=0, atol=1e-12)


def test_without_velocities_positions_are_exact_and_velocities_are_differences(tmp_path):
    demos = _rollout("cheetah3", 60, smooth=True)
    qpos = demos.recorded["qpos"][0]
    np.savez(tmp_path / "run.npz", fps=20.0, **_columns("cheetah3", qpos, None))
    imported = import_qpos([tmp_path / "run.npz"], "cheetah3")
    assert imported.provenance["files"][0]["velocities"] == "differences"
    names = demos.feature_names
    pos = [i for i, n in enumerate(names) if "/pos_" in n]
    vel = [i for i, n in enumerate(names) if "/vel_" in n]
    np.testing.assert_array_equal(imported.episodes[0][:, pos], demos.episodes[0][:, pos])
    error = imported.episodes[0][1:-1, vel] - demos.episodes[0][1:-1, vel]
    scale = np.sqrt(np.mean(demos.episodes[0][1:-1, vel] ** 2))
    assert np.sqrt(np.mean(error**2)) < 0.3 * scale  # 0.15 measured: 20 Hz differences


def test_resampling_a_linear_trajectory_is_exact_and_its_differences_are_its_speed(tmp_path):
    env = make("cheetah3")
    model = env.unwrapped.model
    t = np.arange(31) / 30.0  # 1 s at 30 fps → 21 control frames at 20 Hz
    speed = np.linspace(-1.0, 1.0, model.nv)
    qpos = model.qpos0 + t[:, None] * speed
    np.savez(tmp_path / "line.npz", frequency=30.0, **_columns("cheetah3", qpos, None))
    imported = import_qpos([tmp_path / "line.npz"], "cheetah3")
    control = np.arange(21) * 0.05
    np.testing.assert_allclose(
        imported.recorded["qpos"][0], model.qpos0 + control[:, None] * speed, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(imported.recorded["qvel"][0], np.tile(speed, (21, 1)), atol=1e-9)
    truth = features_of_states(env, imported.recorded["qpos"][0], np.tile(speed, (21, 1)))
    np.testing.assert_allclose(imported.episodes[0], truth, rtol=0, atol=1e-9)


def test_a_humanoid_rollout_and_a_turning_root_quaternion(tmp_path):
    demos = _rollout("humanoid", 10)
    qpos, qvel = demos.recorded["qpos"][0], demos.recorded["qvel"][0]
    np.savez(tmp_path / "run.npz", fps=1 / demos.dt, **_columns("humanoid", qpos, qvel))
    imported = import_qpos([tmp_path / "run.npz"], "humanoid")
    np.testing.assert_array_equal(imported.episodes[0], demos.episodes[0])

    # The root turning about z at 1 rad/s, 50 fps → 66.7 Hz: normalised, about the right angle
    model = make("humanoid").unwrapped.model
    t = np.arange(51) / 50.0
    qpos = np.tile(model.qpos0, (51, 1))
    qpos[:, 3:7] = np.column_stack([np.cos(t / 2), 0 * t, 0 * t, np.sin(t / 2)])
    qpos[25:, 3:7] *= -1  # the same rotations with the other sign: interpolated the short way
    np.savez(tmp_path / "turn.npz", fps=50.0, **_columns("humanoid", qpos, None))
    turn = import_qpos([tmp_path / "turn.npz"], "humanoid")
    quat = turn.recorded["qpos"][0][:, 3:7]
    control = np.arange(len(quat)) * turn.dt
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-12)
    angle = 2 * np.arctan2(quat[:, 3] * np.sign(quat[:, 0]), np.abs(quat[:, 0]))
    np.testing.assert_allclose(angle, control, atol=1e-4)
    np.testing.assert_allclose(turn.recorded["qvel"][0][:, 5], 1.0, atol=1e-3)  # ω_z


def test_fill_missing_holds_the_root_at_its_start(tmp_path):
    demos = _rollout("cheetah3", 20)
    qpos = demos.recorded["qpos"][0]
    columns = _columns("cheetah3", qpos, None)
    del columns["rootx"], columns["rootz"]  # joint angles only: no root translation
    np.savez(tmp_path / "angles.npz", fps=20.0, **columns)
    imported = import_qpos([tmp_path / "angles.npz"], "cheetah3", fill_missing=True)
    assert imported.provenance["files"][0]["filled_at_initial_pose"] == ["rootx", "rootz"]
    names = demos.feature_names
    relative = [i for i, n in enumerate(names) if "/pos_rel/" in n or "/pos_norm/" in n]
    np.testing.assert_allclose(
        imported.episodes[0][:, relative], demos.episodes[0][:, relative], rtol=0, atol=1e-12
    )
    # world positions: the recording's less the root's translation (rootx along x, rootz along z)
    for axis, root in (("x", 0), ("z", 1)):
        column = names.index(f"front/tip/pos_abs/{axis}")
        np.testing.assert_allclose(
            imported.episodes[0][:, column],
            demos.episodes[0][:, column] - qpos[:, root],
            rtol=0,
            atol=1e-12,
        )


def test_malformed_inputs_are_one_line(tmp_path, capsys):
    demos = _rollout("cheetah3", 5)
    columns = _columns("cheetah3", demos.recorded["qpos"][0], None)
    out = str(tmp_path / "o.npz")

    def run(name: str, *extra: str) -> list[str]:
        return [
            "demos",
            "import-qpos",
            str(tmp_path / name),
            "--robot",
            "cheetah3",
            *extra,
            "-o",
            out,
        ]

    partial = {k: v for k, v in columns.items() if k not in ("bthigh", "ffoot")}
    np.savez(tmp_path / "partial.npz", fps=20.0, **partial)
    one_line(
        capsys, run("partial.npz"), "partial.npz: the file has no column for 2 robot coordinates",
        "['bthigh', 'ffoot']", "--map FILE=ROBOT", "--fill-missing",
    )  # fmt: skip
    np.savez(tmp_path / "nofps.npz", **columns)
    one_line(capsys, run("nofps.npz"), "nofps.npz: states no frame rate: give --fps")
    one_line(capsys, run("nofps.npz", "--fps", "-3"), "frame rate -3.0 is not a positive")
    np.savez(tmp_path / "ragged.npz", fps=20.0, **{**columns, "bthigh": np.zeros(3)})
    one_line(capsys, run("ragged.npz"), "ragged.npz: expected columns of one length")
    np.savez(tmp_path / "nan.npz", fps=20.0, **{**columns, "bshin": np.full(6, np.nan)})
    one_line(capsys, run("nan.npz"), "nan.npz: column 'bshin' is not finite at frame 0")
    np.savez(tmp_path / "matrix.npz", fps=20.0, **{**columns, "bshin": np.zeros((6, 2))})
    one_line(capsys, run("matrix.npz"), "field 'bshin' is a float64 array of shape (6, 2)")
    short = {k: v[:1] for k, v in columns.items()}
    np.savez(tmp_path / "short.npz", fps=20.0, **short)
    one_line(capsys, run("short.npz"), "short.npz: 1 control frame at dt=0.05s")
    (tmp_path / "notes.txt").write_text("rootx\n1\n")
    one_line(capsys, run("notes.txt"), "expected a .npz or .csv joint-angle file")
    (tmp_path / "bad.csv").write_text("rootx,rootz\n1,x\n")
    one_line(capsys, run("bad.csv", "--fps", "20"), "bad.csv: a frame is not numbers")
    np.savez(tmp_path / "ok.npz", fps=20.0, **columns)
    one_line(capsys, run("ok.npz", "--map", "a=hip"), "joint map targets ['hip'] are not joints")
    one_line(capsys, run("ok.npz", "--map", "a-hip"), "--map 'a-hip': expected FILE_JOINT")
    one_line(capsys, run("missing.npz"), "missing.npz: no such joint-angle file")
    one_line(
        capsys, run("ok.npz", "--morphology", "bthigh=9"), "bthigh"
    )  # out of its bounds: the morphology space's line
    assert math.isfinite(demos.dt)


def test_the_heading_frame_is_the_recording_frame(tmp_path):
    env = make("cheetah3", max_episode_steps=10, feature_frame="heading")
    demos = record(env, lambda obs: np.full(6, 0.3), 1, seed=1)
    qpos, qvel = demos.recorded["qpos"][0], demos.recorded["qvel"][0]
    np.savez(tmp_path / "run.npz", fps=20.0, **_columns("cheetah3", qpos, qvel))
    imported = import_qpos([tmp_path / "run.npz"], "cheetah3", frame="heading")
    assert imported.feature_names == demos.feature_names
    np.testing.assert_array_equal(imported.episodes[0], demos.episodes[0])
