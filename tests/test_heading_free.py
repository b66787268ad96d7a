"""Heading-free features (issue 26): in the heading frame a demonstration turned about world z
has the same feature table; in the world frame it has not (W then measures heading, not gait)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from coil.envs import make
from coil.markers import FeatureSelection, column_indices, feature_names, refresh_kinematics

ANGLES = (0.35, 1.26, -2.5, np.pi)  # about 20° and 72°, the two headings, and more


def trajectory(env, steps: int = 40, seed: int = 0) -> list[tuple[np.ndarray, ...]]:
    """``(qpos, qvel, features)`` of the reset state and of each step under seeded random
    actions (up to ``steps``, fewer if the episode ends)."""
    base = env.unwrapped
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    states = [(base.data.qpos.copy(), base.data.qvel.copy(), info["features"].copy())]
    for _ in range(steps):
        action = rng.uniform(env.action_space.low, env.action_space.high)
        _, _, terminated, truncated, info = env.step(action)
        states.append((base.data.qpos.copy(), base.data.qvel.copy(), info["features"].copy()))
        if terminated or truncated:
            break
    return states


def rotated_features(env, qpos: np.ndarray, qvel: np.ndarray, angle: float) -> np.ndarray:
    """The feature table of the free-joint state ``(qpos, qvel)`` turned by ``angle`` about
    world z: root position, orientation and linear velocity (world frame in MuJoCo's free joint)
    rotated; joint angles and the root's angular velocity (body frame) unchanged."""
    base = env.unwrapped
    c, s = np.cos(angle), np.sin(angle)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    q, v = qpos.copy(), qvel.copy()
    q[:3] = rz @ qpos[:3]
    turn = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    mujoco.mju_mulQuat(q[3:7], turn, qpos[3:7].copy())
    v[:3] = rz @ qvel[:3]
    base.set_state(q, v)
    refresh_kinematics(base.model, base.data)
    return base.markers.read(base.data)


@pytest.fixture(scope="module")
def humanoid_runs():
    """The same seeded humanoid episode with its features in each frame."""
    runs = {}
    for frame in ("world", "heading"):
        env = make("humanoid", feature_frame=frame)
        runs[frame] = (env, trajectory(env))
    return runs


def test_a_demonstration_turned_about_z_has_the_same_heading_features(humanoid_runs):
    env, states = humanoid_runs["heading"]
    assert len(states) > 10  # the humanoid stays up long enough to move
    for angle in ANGLES:
        for qpos, qvel, features in states:
            got = rotated_features(env, qpos, qvel, angle)
            np.testing.assert_allclose(got, features, rtol=0, atol=1e-9)


def test_in_the_world_frame_a_turned_demonstration_differs(humanoid_runs):
    env, states = humanoid_runs["world"]
    selection = FeatureSelection(torso_velocity=True, head=True)  # the humanoid tasks' φ
    cols = column_indices(env.unwrapped.feature_names, selection.names(env.unwrapped.robot.layout))
    for angle in ANGLES:
        gaps = [
            np.abs(rotated_features(env, qpos, qvel, angle)[cols] - features[cols]).max()
            for qpos, qvel, features in states
        ]
        assert min(gaps) > 0.05, angle


def test_heights_stay_and_both_frames_simulate_the_same_episode(humanoid_runs):
    """The frame changes what is read, not the physics: the same states; heights (hz) are the
    world's z, horizontal lengths are kept."""
    (world_env, world), (heading_env, heading) = humanoid_runs["world"], humanoid_runs["heading"]
    assert len(world) == len(heading)
    w_names, h_names = world_env.unwrapped.feature_names, heading_env.unwrapped.feature_names
    z = [i for i, n in enumerate(w_names) if n.endswith("/z") and "/pos_" in n]
    hz = column_indices(h_names, [w_names[i][:-1] + "hz" for i in z])
    xy = column_indices(w_names, ["left_leg/foot/pos_rel/x", "left_leg/foot/pos_rel/y"])
    hxy = column_indices(h_names, ["left_leg/foot/pos_rel/hx", "left_leg/foot/pos_rel/hy"])
    for (qw, vw, fw), (qh, vh, fh) in zip(world, heading, strict=True):
        np.testing.assert_array_equal(qw, qh)
        np.testing.assert_array_equal(vw, vh)
        np.testing.assert_allclose(fh[hz], fw[z], rtol=0, atol=1e-12)
        assert np.linalg.norm(fh[hxy]) == pytest.approx(np.linalg.norm(fw[xy]), abs=1e-12)


def test_a_planar_robot_has_yaw_zero_so_its_relative_features_are_the_worlds():
    """The cheetah pitches about y only: the heading frame renames its relative columns and moves
    the origin of its absolute positions to the root's ground point."""
    world, heading = make("cheetah3"), make("cheetah3", feature_frame="heading")
    w_names, h_names = world.unwrapped.feature_names, heading.unwrapped.feature_names
    assert w_names == feature_names(world.unwrapped.robot.layout)  # the default is unchanged
    assert h_names == tuple(n[:-1] + "h" + n[-1] for n in w_names)
    rel = [i for i, n in enumerate(w_names) if "_rel/" in n or "_norm/" in n or "vel_" in n]
    x_abs = [i for i, n in enumerate(w_names) if n.endswith("pos_abs/x")]
    z_abs = [i for i, n in enumerate(w_names) if n.endswith("pos_abs/z")]
    for (_, _, fw), (_, _, fh) in zip(trajectory(world), trajectory(heading), strict=True):
        np.testing.assert_allclose(fh[rel], fw[rel], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fh[z_abs], fw[z_abs], rtol=0, atol=1e-12)
        shift = fw[x_abs] - fh[x_abs]  # the root's x: one shift for every marker
        assert np.ptp(shift) < 1e-12 and abs(shift[0]) > 1e-3


def test_the_selection_names_its_frame_and_a_table_of_the_other_frame_lacks_them():
    env = make("cheetah2", feature_frame="heading")
    layout, table = env.unwrapped.robot.layout, env.unwrapped.feature_names
    selection = FeatureSelection(markers=("knee", "tip"), frame="heading")
    names = selection.names(layout)
    assert names and all(n.rsplit("/", 1)[1] in ("hx", "hy", "hz") for n in names)
    assert len(column_indices(table, names)) == len(names)
    assert selection.to_json()["frame"] == "heading"
    with pytest.raises(KeyError, match="are not in the feature table"):
        column_indices(table, FeatureSelection(markers=("knee", "tip")).names(layout))
    with pytest.raises(
        ValueError, match=r"^feature frame 'yaw' is not one of \('world', 'heading'\)$"
    ):
        FeatureSelection(frame="yaw")
    with pytest.raises(ValueError, match="^feature frame 'body' is not one of"):
        make("cheetah2", feature_frame="body")


def test_a_run_compares_heading_features_when_its_config_says_so(tmp_path):
    """``metric.frame=heading``: the run's environments compute the heading table and φ names its
    columns; demonstrations recorded in the world frame are refused, naming what they lack."""
    from coil.config import RunConfig
    from coil.demos.format import DemonstrationFormatError
    from coil.demos.recorder import record
    from coil.train.problem import Problem

    env = make("cheetah2", feature_frame="heading", max_episode_steps=20)
    heading_demos = record(env, lambda obs: np.zeros(4), 2)
    world_demos = record(make("cheetah2", max_episode_steps=20), lambda obs: np.zeros(4), 2)
    settings = {"task": "cheetah-2to3", "method": "sail", "schedule.max_episode_steps": 20}
    config = RunConfig().with_overrides({**settings, "metric.frame": "heading"})
    problem = Problem(config, heading_demos)
    assert problem.eval_env.unwrapped.feature_frame == "heading"
    assert problem.make_env().unwrapped.feature_frame == "heading"
    assert problem.phi_names[:3] == ("back/knee/pos_norm/hx", "back/knee/pos_norm/hy",
                                     "back/knee/pos_norm/hz")  # fmt: skip
    assert problem.baseline > 0
    with pytest.raises(DemonstrationFormatError, match="back/knee/pos_norm/hx"):
        Problem(config, world_demos)
    world = Problem(RunConfig().with_overrides(settings), world_demos)
    assert world.eval_env.unwrapped.feature_frame == "world"
    assert "feature_frame" not in world.eval_env.spec.kwargs  # the default env, as before
    assert world.phi_names == tuple(n.replace("/h", "/") for n in problem.phi_names)
    with pytest.raises(ValueError, match=r"^metric\.frame = 'yaw' is not allowed; expected one of"):
        RunConfig().with_overrides({"metric.frame": "yaw"})
