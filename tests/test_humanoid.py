"""The scalable humanoid: Gymnasium's Humanoid-v5 at ξ₀, clean physics over the bounds, markers."""

from __future__ import annotations

import itertools

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from coil.envs import register_envs
from coil.envs.humanoid import HumanoidEnv
from coil.markers import MarkerReader, refresh_kinematics
from coil.robots import get_robot
from coil.robots.humanoid import Humanoid, standing_height

register_envs()  # the coil/... ids used by gym.make below

ROBOT = Humanoid()
SPACE = ROBOT.space
CORNERS = [np.array(c) for c in itertools.product([0.5, 2.0], repeat=3)]
RANDOM = [SPACE.sample(np.random.default_rng(1000 + i)) for i in range(20)]
# Exact match is expected (same model, same calls); the tolerance only absorbs platform noise.
TRAJECTORY_ATOL = 1e-9


@pytest.fixture(scope="module")
def gym_model() -> mujoco.MjModel:
    env = gym.make("Humanoid-v5")
    model = env.unwrapped.model
    env.close()
    return model


def names(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) for i in range(count)]


# ----- (a) the default body is Gymnasium's -------------------------------------------------------
def test_default_model_equals_humanoid_v5(gym_model):
    model = ROBOT.build()
    for obj, count in (
        (mujoco.mjtObj.mjOBJ_BODY, "nbody"),
        (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
        (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
        (mujoco.mjtObj.mjOBJ_TENDON, "ntendon"),
    ):
        assert getattr(model, count) == getattr(gym_model, count), count
        assert names(model, obj, getattr(model, count)) == names(
            gym_model, obj, getattr(gym_model, count)
        )
    for field in (
        "body_mass",
        "body_inertia",
        "geom_size",
        "geom_pos",
        "body_pos",
        "body_quat",
        "body_ipos",
        "geom_quat",
        "jnt_pos",
        "jnt_axis",
        "jnt_range",
        "qpos0",
        "dof_armature",
        "dof_damping",
        "actuator_gear",
        "actuator_ctrlrange",
    ):
        np.testing.assert_allclose(
            getattr(model, field), getattr(gym_model, field), atol=1e-6, err_msg=field
        )
    assert model.opt.timestep == gym_model.opt.timestep == 0.003
    assert ROBOT.frame_skip == 5
    assert ROBOT.control_dt == pytest.approx(0.015)
    assert get_robot("humanoid").space == SPACE
    assert SPACE.names == ("torso", "arms", "legs")


# ----- (b) the task is Gymnasium's ---------------------------------------------------------------
def test_trajectory_matches_humanoid_v5():
    """Random actions from a seeded RNG; both reset on termination (humanoids fall in ~25 steps)."""
    ours, theirs = gym.make("coil/Humanoid-v0"), gym.make("Humanoid-v5")
    obs_a, _ = ours.reset(seed=7)
    obs_b, _ = theirs.reset(seed=7)
    assert obs_a.shape == obs_b.shape == (348,)
    np.testing.assert_allclose(obs_a, obs_b, atol=TRAJECTORY_ATOL)
    rng = np.random.default_rng(0)
    terminations = 0
    for t in range(250):
        action = rng.uniform(-0.4, 0.4, size=17).astype(np.float32)
        obs_a, rew_a, term_a, trunc_a, info_a = ours.step(action)
        obs_b, rew_b, term_b, trunc_b, info_b = theirs.step(action)
        np.testing.assert_allclose(obs_a, obs_b, atol=TRAJECTORY_ATOL, err_msg=f"step {t}")
        assert rew_a == pytest.approx(rew_b, abs=TRAJECTORY_ATOL), t
        assert term_a == term_b, f"termination differs at step {t}"
        assert not (trunc_a or trunc_b)
        for key in (
            "reward_survive",
            "reward_forward",
            "reward_ctrl",
            "reward_contact",
            "x_velocity",
            "x_position",
        ):
            assert info_a[key] == pytest.approx(info_b[key], abs=TRAJECTORY_ATOL), (t, key)
        terms = sum(
            info_a[k] for k in ("reward_survive", "reward_forward", "reward_ctrl", "reward_contact")
        )
        assert rew_a == pytest.approx(terms)
        if term_a:
            terminations += 1
            ours.reset()
            theirs.reset()
    assert terminations >= 3  # the comparison crossed several episodes and resets


@pytest.mark.filterwarnings("ignore:.*Box observation space (minimum|maximum):UserWarning")
def test_check_env_and_render():
    env = gym.make("coil/Humanoid-v0", render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=False)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    env.close()


# ----- (c) clean physics across the box ---------------------------------------------------------
def test_bodies_start_clear_and_healthy():
    """At qpos0 no two body parts overlap, and the start pose is inside the healthy range."""
    env = HumanoidEnv()
    for xi in [SPACE.default, *CORNERS, *RANDOM]:
        env.set_morphology(xi)
        env.reset(seed=0)
        model = env.model
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        overlaps = [
            (model.geom(c.geom1).name, model.geom(c.geom2).name)
            for c in data.contact[: data.ncon]
            if floor not in (c.geom1, c.geom2)
        ]
        assert overlaps == [], (xi, overlaps)
        low, high = env.healthy_z_range
        assert low < env.init_qpos[2] < high, xi
        sole = data.geom_xpos[[model.geom("left_foot").id, model.geom("right_foot").id], 2]
        np.testing.assert_allclose(sole - 0.075, 0.107027, atol=1e-5)  # same start clearance


@pytest.mark.slow
@pytest.mark.parametrize(
    "xi",
    [SPACE.bounds[0], SPACE.bounds[1], *RANDOM],
    ids=["lower", "upper", *(f"random{i}" for i in range(len(RANDOM)))],
)
def test_morphology_runs_without_warnings(xi):
    env = gym.make("coil/Humanoid-v0", morphology=xi)
    env.action_space.seed(0)
    env.reset(seed=0)
    data = env.unwrapped.data

    def assert_no_warnings(step: int) -> None:
        counts = {
            mujoco.mjtWarning(i).name: data.warning[i].number
            for i in range(len(data.warning))
            if data.warning[i].number
        }
        assert counts == {}, (xi, step, counts)

    for step in range(1000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not info.get("diverged", False), (xi, step)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward), (xi, step)
        assert np.all(np.isfinite(info["features"])), (xi, step)
        if terminated or truncated:
            assert_no_warnings(step)  # mj_resetData clears the counters
            env.reset()
    assert_no_warnings(1000)


# ----- (d) markers ----------------------------------------------------------------------------
def _features_at_qpos0(xi) -> tuple[mujoco.MjModel, mujoco.MjData, dict[str, float]]:
    model = ROBOT.build(xi)
    data = mujoco.MjData(model)
    refresh_kinematics(model, data)
    reader = MarkerReader(model, ROBOT.layout)
    return model, data, dict(zip(reader.names, reader.read(data), strict=True))


def _cumulative_lengths(features: dict[str, float]) -> dict[str, float]:
    """Per non-base marker, the ``pos_norm`` denominator: ‖pos_rel‖ / ‖pos_norm‖."""
    out = {}
    for limb in ROBOT.layout.limbs:
        for marker in limb.markers[1:]:
            key = f"{limb.name}/{marker}"
            rel = np.array([features[f"{key}/pos_rel/{a}"] for a in "xyz"])
            norm = np.array([features[f"{key}/pos_norm/{a}"] for a in "xyz"])
            out[key] = float(np.linalg.norm(rel) / np.linalg.norm(norm))
    return out


def test_markers_sit_on_the_segments():
    model, data, _ = _features_at_qpos0(SPACE.default)

    def site(name):
        return data.site(name).xpos

    for side in ("left", "right"):
        thigh, shin, foot = (model.body(f"{side}_{b}") for b in ("thigh", "shin", "foot"))
        offsets = shin.pos + foot.pos + model.geom(f"{side}_foot").pos  # leg bodies: no rotation
        expected = site(f"{side}_leg/hip") + data.body(thigh.id).xmat.reshape(3, 3) @ offsets
        np.testing.assert_allclose(site(f"{side}_leg/foot"), expected, atol=1e-12)
        np.testing.assert_allclose(site(f"{side}_leg/hip"), data.body(thigh.id).xpos)
        np.testing.assert_allclose(site(f"{side}_leg/knee"), data.body(shin.id).xpos)
        np.testing.assert_allclose(site(f"{side}_leg/foot"), data.geom(f"{side}_foot").xpos)
        upper, lower = model.body(f"{side}_upper_arm"), model.body(f"{side}_lower_arm")
        offsets = lower.pos + model.geom(f"{side}_hand").pos
        expected = site(f"{side}_arm/shoulder") + data.body(upper.id).xmat.reshape(3, 3) @ offsets
        np.testing.assert_allclose(site(f"{side}_arm/hand"), expected, atol=1e-12)
        np.testing.assert_allclose(site(f"{side}_arm/elbow"), data.body(lower.id).xpos)
        np.testing.assert_allclose(site(f"{side}_arm/hand"), data.geom(f"{side}_hand").xpos)
    np.testing.assert_allclose(site("torso/root"), data.body("torso").xpos)
    np.testing.assert_allclose(site("torso/head"), data.geom("head").xpos)


def _hip_to_foot(xi) -> float:
    model = ROBOT.build(np.asarray(xi, dtype=float))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return float(np.linalg.norm(data.body("right_foot").xpos - data.body("right_thigh").xpos))


def test_legs_lengthen_thigh_and_shin_only():
    """The authors' rule: ``legs`` multiplies the two capsule lengths; the feet keep their size."""
    default, long = ROBOT.build(), ROBOT.build([1.0, 1.0, 2.0])
    ratio = _hip_to_foot([1, 1, 2]) / _hip_to_foot([1, 1, 1])
    # hip -> foot body: 0.853 m at the default, + (0.34 + 0.3) m at legs = 2
    assert ratio == pytest.approx((0.853 + 0.64) / 0.853, abs=2e-3)
    assert ratio == pytest.approx(1.72, abs=0.04)  # DESIGN §4b's figure for the template
    for side in ("left", "right"):
        thigh, shin = f"{side}_thigh1", f"{side}_shin1"
        assert long.geom(thigh).size[1] == pytest.approx(2 * default.geom(thigh).size[1])
        assert long.geom(shin).size[1] == pytest.approx(2 * default.geom(shin).size[1])
        np.testing.assert_allclose(
            long.geom(f"{side}_foot").size, default.geom(f"{side}_foot").size
        )
        np.testing.assert_allclose(long.geom(f"{side}_foot").pos, default.geom(f"{side}_foot").pos)
        knee = long.body(f"{side}_shin").pos - default.body(f"{side}_shin").pos
        foot = long.body(f"{side}_foot").pos - default.body(f"{side}_foot").pos
        np.testing.assert_allclose(np.abs(knee), [0, 0.01, 0.34], atol=1e-12)
        np.testing.assert_allclose(foot, [0, 0, -0.3], atol=1e-12)
    assert long.body("right_thigh").mass[0] > 1.8 * default.body("right_thigh").mass[0]
    np.testing.assert_allclose(long.body("torso").mass, default.body("torso").mass)


def test_arms_lengthen_upper_and_lower_arm_only():
    default, long = ROBOT.build(), ROBOT.build([1.0, 2.0, 1.0])
    for side in ("left", "right"):
        for geom in (f"{side}_uarm1", f"{side}_larm"):
            assert long.geom(geom).size[1] == pytest.approx(2 * default.geom(geom).size[1])
            assert long.geom(geom).size[0] == default.geom(geom).size[0]
        elbow = long.body(f"{side}_lower_arm").pos - default.body(f"{side}_lower_arm").pos
        np.testing.assert_allclose(np.abs(elbow), [0.16, 0.16, 0.16], atol=1e-12)
        np.testing.assert_allclose(
            long.geom(f"{side}_hand").size, default.geom(f"{side}_hand").size
        )
    np.testing.assert_allclose(long.body("right_thigh").mass, default.body("right_thigh").mass)


def test_torso_doubles_the_trunk_radii_and_offsets():
    default, wide = ROBOT.build(), ROBOT.build([2.0, 1.0, 1.0])
    for geom in ("torso1", "uwaist", "lwaist"):
        assert wide.geom(geom).size[0] == pytest.approx(2 * default.geom(geom).size[0])
    for geom in ("butt", "head", "right_thigh1", "right_foot", "right_uarm1", "right_hand"):
        np.testing.assert_allclose(wide.geom(geom).size, default.geom(geom).size)
    for body in ("lwaist", "pelvis"):
        assert wide.body(body).pos[2] == pytest.approx(2 * default.body(body).pos[2])
    for body in ("right_thigh", "left_upper_arm"):  # attachment points stay
        np.testing.assert_allclose(wide.body(body).pos, default.body(body).pos)
    assert default.geom("head").pos[2] == pytest.approx(0.19)
    assert wide.geom("head").pos[2] == pytest.approx(0.1 * 2 + 0.09)
    assert wide.body("torso").mass[0] > 2 * default.body("torso").mass[0]


# ----- (e) morphology changes between episodes ---------------------------------------------------
def test_set_morphology_applies_at_next_reset():
    env = gym.make("coil/Humanoid-v0")
    env.reset(seed=0)
    mass = env.unwrapped.model.body_mass.sum()
    env.unwrapped.set_morphology([1.5, 1, 1])
    np.testing.assert_array_equal(env.unwrapped.morphology, [1.0, 1.0, 1.0])
    env.step(env.action_space.sample())  # the running episode keeps its body
    assert env.unwrapped.model.body_mass.sum() == mass
    _, info = env.reset()
    np.testing.assert_array_equal(env.unwrapped.morphology, [1.5, 1.0, 1.0])
    np.testing.assert_array_equal(info["morphology"], [1.5, 1.0, 1.0])
    assert env.unwrapped.model.body_mass.sum() > mass
    assert env.unwrapped.healthy_z_range[0] > 1.0


@pytest.mark.parametrize(
    "xi, name", [([2.5, 1, 1], "torso"), ([1, 0.4, 1], "arms"), ([1, 1, np.nan], "legs")]
)
def test_out_of_bounds_morphology_names_the_parameter(xi, name):
    env = HumanoidEnv()
    with pytest.raises(ValueError, match=f"'{name}'"):
        env.set_morphology(xi)
    with pytest.raises(ValueError, match=f"'{name}'"):
        HumanoidEnv(morphology=xi)
    with pytest.raises(ValueError, match="shape"):
        env.set_morphology([1, 1])


# ----- (f) the healthy range scales with the body -----------------------------------------------
def test_healthy_range_scales_with_standing_height():
    env = HumanoidEnv()
    assert env.healthy_z_range == (1.0, 2.0)
    default_height = standing_height(env.model)
    assert default_height == pytest.approx(1.29297, abs=1e-5)
    env.set_morphology([0.5, 0.5, 0.5])
    env.reset(seed=0)
    ratio = standing_height(env.model) / default_height
    # the trunk's vertical offsets (0.26 + 0.165) and the leg segments (0.34 + 0.3) halve
    expected = (default_height - 0.5 * (0.26 + 0.165) - 0.5 * 0.64) / default_height
    assert ratio == pytest.approx(expected, abs=1e-3)
    np.testing.assert_allclose(env.healthy_z_range, (ratio, 2 * ratio))
    env.set_morphology([1.0, 2.0, 1.0])  # arms do not change the standing height
    env.reset(seed=0)
    assert env.healthy_z_range == pytest.approx((1.0, 2.0))


@pytest.mark.parametrize("xi", [[0.5, 0.5, 0.5], [0.5, 1, 1], [1, 1, 0.5], [2, 2, 2]])
def test_scaled_body_standing_still_is_not_terminated(xi):
    env = gym.make("coil/Humanoid-v0", morphology=xi)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(17, dtype=np.float32))
    assert not terminated
    assert info["reward_survive"] == 5.0
    if xi == [0.5, 0.5, 0.5]:  # Gymnasium's fixed range would end this episode at once
        assert env.unwrapped.data.qpos[2] < 1.0
