"""The cheetah bodies: equality with HalfCheetah-v5, geometry edits, robustness."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from coil.envs import register_envs
from coil.robots import get_robot
from coil.robots.cheetah import DEFAULT_HALF_LENGTHS, TOTAL_MASS

register_envs()  # the coil/... ids used by gym.make below

MODEL_FIELDS = [
    "body_mass",
    "body_inertia",
    "body_pos",
    "body_quat",
    "body_ipos",
    "geom_size",
    "geom_pos",
    "geom_quat",
    "jnt_range",
    "jnt_stiffness",
    "dof_damping",
    "dof_armature",
    "actuator_gear",
    "actuator_ctrlrange",
    "dof_invweight0",
]


def _names(model, kind, count):
    return [mujoco.mj_id2name(model, kind, i) for i in range(count)]


def test_cheetah3_default_is_half_cheetah_v5():
    ours = get_robot("cheetah3").build()
    ref = gym.make("HalfCheetah-v5").unwrapped.model
    obj = mujoco.mjtObj
    assert _names(ours, obj.mjOBJ_BODY, ours.nbody) == _names(ref, obj.mjOBJ_BODY, ref.nbody)
    assert _names(ours, obj.mjOBJ_JOINT, ours.njnt) == _names(ref, obj.mjOBJ_JOINT, ref.njnt)
    assert _names(ours, obj.mjOBJ_ACTUATOR, ours.nu) == _names(ref, obj.mjOBJ_ACTUATOR, ref.nu)
    for field in MODEL_FIELDS:
        np.testing.assert_allclose(
            getattr(ours, field), getattr(ref, field), atol=1e-6, err_msg=field
        )


def test_cheetah3_trajectory_matches_half_cheetah_v5():
    """Same seed, same actions: identical observations and rewards (to 1e-9) for 300 steps."""
    ours, ref = gym.make("coil/Cheetah3-v0"), gym.make("HalfCheetah-v5")
    o1, _ = ours.reset(seed=7)
    o2, _ = ref.reset(seed=7)
    np.testing.assert_allclose(o1, o2, atol=1e-12)
    rng = np.random.default_rng(7)
    for _ in range(300):
        action = rng.uniform(-1, 1, 6)
        o1, r1, *_ = ours.step(action)
        o2, r2, *_ = ref.step(action)
        np.testing.assert_allclose(o1, o2, atol=1e-9)
        assert r1 == pytest.approx(r2, abs=1e-9)


def test_cheetah2_structure():
    model = get_robot("cheetah2").build()
    bodies = _names(model, mujoco.mjtObj.mjOBJ_BODY, model.nbody)
    assert bodies == ["world", "torso", "bthigh", "bfoot", "fthigh", "ffoot"]
    assert _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu) == [
        "bthigh",
        "bfoot",
        "fthigh",
        "ffoot",
    ]
    np.testing.assert_allclose(model.actuator_gear[:, 0], [120, 60, 120, 30])
    assert model.body_mass.sum() == pytest.approx(TOTAL_MASS)
    ref = get_robot("cheetah3").build()
    for joint in ("bthigh", "bfoot", "fthigh", "ffoot"):
        np.testing.assert_allclose(model.joint(joint).range, ref.joint(joint).range)
        np.testing.assert_allclose(model.joint(joint).stiffness, ref.joint(joint).stiffness)
    # The foot hangs where the shin used to start.
    np.testing.assert_allclose(model.body("bfoot").pos, ref.body("bshin").pos)


@pytest.mark.parametrize("name", ["cheetah3", "cheetah2"])
def test_length_change_moves_children_and_keeps_mass(name):
    robot = get_robot(name)
    xi = robot.space.default.copy()
    xi[0] *= 1.7  # the back thigh
    model, ref = robot.build(xi), robot.build()
    child = "bshin" if name == "cheetah3" else "bfoot"
    np.testing.assert_allclose(model.body(child).pos, 1.7 * ref.body(child).pos)
    assert model.geom("bthigh").size[1] == pytest.approx(1.7 * DEFAULT_HALF_LENGTHS["bthigh"])
    assert model.body_mass.sum() == pytest.approx(TOTAL_MASS)
    # Mass follows the geometry: the longer thigh is heavier than before, the torso lighter.
    assert model.body("bthigh").mass > ref.body("bthigh").mass
    assert model.body("torso").mass < ref.body("torso").mass


def _corner_morphologies(space, n_random=20, seed=0):
    rng = np.random.default_rng(seed)
    return [space.bounds[0], space.bounds[1]] + [space.sample(rng) for _ in range(n_random)]


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["coil/Cheetah3-v0", "coil/Cheetah2-v0"])
def test_extreme_and_random_morphologies_are_stable(env_id):
    env = gym.make(env_id)
    space = env.unwrapped.robot.space
    rng = np.random.default_rng(1)
    for xi in _corner_morphologies(space):
        env.unwrapped.set_morphology(xi)
        env.reset(seed=0)
        data = env.unwrapped.data
        for t in range(1000):
            obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            assert not info.get("diverged"), f"{xi} diverged at step {t}"
            assert not term
            assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert trunc, "cheetah episodes run 1000 steps then truncate"
        warnings = [w.number for w in data.warning]
        assert sum(warnings) == 0, f"MuJoCo warnings {warnings} at morphology {xi}"


@pytest.mark.parametrize("env_id", ["coil/Cheetah3-v0", "coil/Cheetah2-v0"])
def test_check_env(env_id):
    check_env(gym.make(env_id).unwrapped, skip_render_check=False)


def test_set_morphology_applies_at_next_reset():
    env = gym.make("coil/Cheetah3-v0")
    env.reset(seed=0)
    base = env.unwrapped
    xi = base.robot.space.default * 1.5
    base.set_morphology(xi)
    np.testing.assert_allclose(base.morphology, base.robot.space.default)  # not yet
    env.step(np.zeros(6))
    env.reset(seed=0)
    np.testing.assert_allclose(base.morphology, xi)
    assert base.model.geom("bshin").size[1] == pytest.approx(1.5 * 0.15)
    with pytest.raises(ValueError, match="'bfoot'"):
        base.set_morphology(np.r_[xi[:2], 10.0, xi[3:]])


def test_make_with_morphology_and_bad_action():
    xi = get_robot("cheetah2").space.default * 0.5
    env = gym.make("coil/Cheetah2-v0", morphology=xi)
    np.testing.assert_allclose(env.unwrapped.morphology, xi)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="expected \\(4,\\)"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(np.array([0, np.nan, 0, 0]))
