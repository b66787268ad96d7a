"""Body files can say "nothing follows this segment" (``move = []``) and "no clipping"
(``clip_qvel = inf``), and a refusal says what to write instead. Gymnasium's Swimmer-v5 needs
both: its front segment's far end is the swimmer's free nose, and its observation is not
clipped. ``examples/swimmer/swimmer.toml`` is Swimmer-v5 at the default body, infos included
(``lateral_joint`` names the y coordinate)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from coil.envs import make
from coil.robots import get_robot
from coil.robots.mjcf import BodyFileError, load_body

ROOT = Path(__file__).resolve().parents[1]
SWIMMER = ROOT / "examples" / "swimmer" / "swimmer.toml"
FIELDS = ["body_mass", "body_inertia", "body_pos", "body_ipos", "geom_size", "geom_pos",
          "geom_quat", "jnt_range", "jnt_pos", "qpos0", "dof_armature"]  # fmt: skip


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = SWIMMER.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / "swimmer.toml"
    path.write_text(text.replace(old, new))
    return path


def test_the_swimmer_example_is_swimmer_v5_with_its_infos():
    ours, ref = make(SWIMMER), gym.make("Swimmer-v5")
    for field in FIELDS:
        np.testing.assert_array_equal(
            getattr(ours.unwrapped.model, field), getattr(ref.unwrapped.model, field), field
        )
    o1, _ = ours.reset(seed=0)
    o2, _ = ref.reset(seed=0)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for _ in range(300):
        action = rng.uniform(-1, 1, 2)
        obs, reward, _, _, info = ours.step(action)
        ref_obs, ref_reward, _, _, ref_info = ref.step(action)
        np.testing.assert_array_equal(obs, ref_obs)
        assert reward == ref_reward
        for key in ("y_position", "y_velocity", "distance_from_origin", "x_velocity"):
            assert info[key] == ref_info[key], key
    assert ours.unwrapped.task.clip_qvel is None  # clip_qvel = inf: no clipping


def test_move_empty_lengthens_the_front_segment_and_moves_no_body():
    robot = get_robot(str(SWIMMER))
    assert robot.body.parameters[0].move == ((),)
    default, longer = robot.build(), robot.build(np.array([1.4, 1.0, 1.0]))
    mid = mujoco.mj_name2id(default, mujoco.mjtObj.mjOBJ_BODY, "mid")
    np.testing.assert_array_equal(longer.body_pos[mid], default.body_pos[mid])  # mid stays
    torso = mujoco.mj_name2id(default, mujoco.mjtObj.mjOBJ_BODY, "torso")
    geom = default.body_geomadr[torso]
    assert longer.geom_size[geom, 1] == pytest.approx(0.7)  # half of 1.4 m
    assert longer.geom_pos[geom, 0] == pytest.approx(0.5 + 0.7)  # from the neck forward


@pytest.mark.parametrize(
    ("old", "new", "fragments"),
    [
        ("move = []", 'move = "nothing"', ["parameters.front.move", "[] for none"]),
        ("move = []", "move = [1]", ["parameters.front.move", "[] for none"]),
        ("clip_qvel = inf", "clip_qvel = 0", ["task.clip_qvel", "inf (or no key) for no clip"]),
        ("clip_qvel = inf", "clip_qvel = -inf", ["task.clip_qvel", "inf (or no key)"]),
        ('lateral_joint = "slider2"', 'lateral_joint = "motor1_rot"', ["a slide joint"]),
    ],
)
def test_refusals_say_what_to_write(tmp_path, old, new, fragments):
    with pytest.raises(BodyFileError) as err:
        load_body(_variant(tmp_path, old, new))
    for fragment in fragments:
        assert fragment in str(err.value), (fragment, str(err.value))


def test_no_clip_key_and_clip_inf_are_the_same(tmp_path):
    without = load_body(_variant(tmp_path, "clip_qvel = inf", ""))
    assert without.task.clip_qvel is None
    clipped = load_body(_variant(tmp_path, "clip_qvel = inf", "clip_qvel = 10.0"))
    assert clipped.task.clip_qvel == 10.0
