"""Gymnasium's 3-D locomotion tasks stated in a body file: the Ant example is Ant-v5 and the
Hopper example Hopper-v5 at the default body (model and trajectory), and the task keys they need
(a free joint's coordinate, contact cost and forces, reset-noise distributions, forward motion
from a body, a state range) reject bad values with one line naming the key."""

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
ANT = ROOT / "examples" / "ant" / "ant.toml"
HOPPER = ROOT / "examples" / "hopper" / "hopper.toml"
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
    "geom_margin",
    "geom_contype",
    "geom_conaffinity",
    "jnt_type",
    "jnt_range",
    "jnt_pos",
    "jnt_axis",
    "qpos0",
    "dof_damping",
    "dof_armature",
    "actuator_gear",
    "actuator_ctrlrange",
    "dof_invweight0",
]
CASES = [(ANT, "Ant-v5", "gymnasium:ant.xml"), (HOPPER, "Hopper-v5", "gymnasium:hopper.xml")]


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str | None]:
    return [mujoco.mj_id2name(model, kind, i) for i in range(count)]


@pytest.mark.parametrize(("body", "env_id", "xml"), CASES, ids=["ant", "hopper"])
def test_default_body_is_gymnasiums_model(body, env_id, xml):
    ours = get_robot(xml, body=body).build()
    ref = gym.make(env_id).unwrapped.model
    obj = mujoco.mjtObj
    for kind, n in (
        (obj.mjOBJ_BODY, "nbody"),
        (obj.mjOBJ_JOINT, "njnt"),
        (obj.mjOBJ_GEOM, "ngeom"),
    ):
        assert _names(ours, kind, getattr(ours, n)) == _names(ref, kind, getattr(ref, n))
    assert (ours.nu, ours.nq, ours.nv) == (ref.nu, ref.nq, ref.nv)
    assert ours.opt.timestep == ref.opt.timestep and ours.opt.integrator == ref.opt.integrator
    for field in MODEL_FIELDS:
        np.testing.assert_array_equal(getattr(ours, field), getattr(ref, field), err_msg=field)


def _run_both(body: Path, env_id: str, steps: int = 1000) -> dict[str, float]:
    """``steps`` seeded random actions through both environments from ``reset(seed=0)``, each
    episode end followed by the same seeded reset in both; the largest differences seen."""
    ours, ref = make(body), gym.make(env_id)
    o1, _ = ours.reset(seed=0)
    o2, _ = ref.reset(seed=0)
    np.testing.assert_array_equal(o1, o2)
    assert o1.shape == ref.observation_space.shape
    rng = np.random.default_rng(0)
    out = {"obs": 0.0, "reward": 0.0, "contact": 0.0, "ends": 0, "terminations": 0}
    for step in range(steps):
        action = rng.uniform(-1, 1, ref.action_space.shape)
        o1, r1, t1, u1, i1 = ours.step(action)
        o2, r2, t2, u2, i2 = ref.step(action)
        assert (t1, u1) == (t2, u2), f"step {step}: ended {t1, u1}, Gymnasium {t2, u2}"
        out["obs"] = max(out["obs"], float(np.abs(o1 - o2).max()))
        out["reward"] = max(out["reward"], abs(r1 - r2))
        for key in ("x_position", "y_position", "x_velocity", "y_velocity"):
            if key in i2:
                assert i1[key] == pytest.approx(i2[key], abs=1e-12), key
        if "reward_contact" in i2:
            out["contact"] = max(out["contact"], abs(i1["reward_contact"] - i2["reward_contact"]))
            assert i2["reward_contact"] == 0 or i1["reward_contact"] != 0
        if t1 or u1:
            out["ends"] += 1
            out["terminations"] += int(t1)
            o1, _ = ours.reset(seed=step + 1)
            o2, _ = ref.reset(seed=step + 1)
            np.testing.assert_array_equal(o1, o2)
    return out


def test_default_ant_steps_like_ant_v5():
    """1000 steps: observations (105: qpos[2:], qvel, clipped cfrc_ext[1:]), rewards with the
    contact cost, and terminations (the torso's z outside [0.2, 1.0]) as Ant-v5's."""
    seen = _run_both(ANT, "Ant-v5")
    assert seen["obs"] <= 1e-12 and seen["reward"] <= 1e-12 and seen["contact"] <= 1e-15
    assert seen["terminations"] >= 1  # the healthy-z check was exercised (2 with these seeds)


def test_default_hopper_steps_like_hopper_v5():
    seen = _run_both(HOPPER, "Hopper-v5")
    assert seen["obs"] <= 1e-12 and seen["reward"] <= 1e-12
    assert seen["terminations"] >= 10  # falls end episodes (44 with these seeds)


def test_ant_reset_noise_is_uniform_on_qpos_and_normal_on_qvel():
    env = make(ANT).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)  # Gymnasium's np_random for seed 0
    qpos = env.init_qpos + rng.uniform(-0.1, 0.1, env.model.nq)
    qvel = env.init_qvel + 0.1 * rng.standard_normal(env.model.nv)
    np.testing.assert_array_equal(env.data.qpos, qpos)
    np.testing.assert_array_equal(env.data.qvel, qvel)


def test_free_joint_healthy_range_reads_its_coordinate_ends_included():
    """The ant's healthy range checks the free joint's z (qpos[2]), [0.2, 1.0] with the ends."""
    env = make(ANT).unwrapped
    env.reset(seed=0)
    assert env._healthy_ranges == [(2, 0.2, 1.0)]
    qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()
    for z, healthy in ((0.2, True), (1.0, True), (0.19, False), (1.01, False), (0.55, True)):
        qpos[2] = z
        env.set_state(qpos, qvel)
        assert env.is_healthy is healthy, z
    qpos[2], qvel[0] = 0.55, np.inf  # Ant-v5: a non-finite state is unhealthy
    env.set_state(qpos, qvel)
    assert not env.is_healthy


def test_hopper_state_range_ends_the_episode():
    env = make(HOPPER).unwrapped
    env.reset(seed=0)
    qpos, qvel = env.data.qpos.copy(), env.data.qvel.copy()
    qpos[0] = 150.0  # rootx: skipped (Hopper-v5 checks state[2:] of (qpos, qvel))
    env.set_state(qpos, qvel)
    assert env.is_healthy
    qvel[0] = 150.0  # rootx's velocity: checked
    env.set_state(qpos, qvel)
    assert not env.is_healthy and env._terminated()


def test_taller_hopper_scales_its_healthy_height():
    space = get_robot(str(HOPPER)).space
    short, tall = (make(HOPPER, morphology=b).unwrapped for b in space.bounds)
    assert make(HOPPER).unwrapped._healthy_ranges[0][1:] == (0.7, np.inf)
    assert short._healthy_ranges[0][1] < 0.7 < tall._healthy_ranges[0][1]
    assert short.init_qpos[1] < 1.25 < tall.init_qpos[1]  # torso height at rest


def test_forward_motion_from_a_free_joint_is_its_x(tmp_path):
    """``forward_joint`` naming a free joint differences its x (qpos[0]): here the same as the
    torso body's x up to MuJoCo's one-substep lag of ``xpos``."""
    text = ANT.read_text().replace('forward_body = "torso"', 'forward_joint = "root"', 1)
    path = tmp_path / "ant_free_joint_forward.toml"
    path.write_text(text)
    ours, ref = make(path), make(ANT)
    ours.reset(seed=1)
    ref.reset(seed=1)
    rng = np.random.default_rng(1)
    gaps = []
    for _ in range(20):
        action = rng.uniform(-1, 1, 8)
        _, _, _, _, info = ours.step(action)
        _, _, _, _, body = ref.step(action)
        assert info["x_position"] == ours.unwrapped.data.qpos[0]
        gaps.append(abs(info["x_velocity"] - body["x_velocity"]))
    # velocities of about 0.3 m/s: 0.007 apart on average here, 0.055 at most (an impact)
    assert 0 < np.mean(gaps) < 0.02 and max(gaps) < 0.2


def _zero_action_steps(env: gym.Env, limit: int = 100) -> int:
    """Steps a body lasts with zero controls (``limit`` if it never terminates)."""
    for step in range(1, limit + 1):
        if env.step(np.zeros(env.action_space.shape))[2]:
            return step
    return limit


def test_a_start_in_joint_ranges_keeps_a_long_legged_ant_from_being_launched(tmp_path):
    """Ant-v5 starts its ankles at 0 rad, outside their 30°-70° ranges: the limit kicks them
    down at the first step, and on a 1.3 × body that throws the torso above the healthy 1.0
    within a few steps. ``start_in_joint_ranges`` clips the start into the ranges (off by
    default: the example stays Ant-v5)."""
    text = ANT.read_text().replace("[task]\n", "[task]\nstart_in_joint_ranges = true\n", 1)
    assert "start_in_joint_ranges = true" in text
    clipped = tmp_path / "ant_in_ranges.toml"
    clipped.write_text(text)
    space = get_robot(str(ANT)).space
    long = np.asarray(space.default) * 1.3
    as_is, inside = make(ANT, morphology=long), make(clipped, morphology=long)
    as_is.reset(seed=0)
    inside.reset(seed=0)
    m, qpos = inside.unwrapped.model, inside.unwrapped.data.qpos
    limited = [j for j in range(m.njnt) if m.jnt_limited[j] and m.jnt_type[j] != 0]
    out = [
        j
        for j in limited
        if not m.jnt_range[j][0] <= as_is.unwrapped.data.qpos[m.jnt_qposadr[j]] <= m.jnt_range[j][1]
    ]
    assert len(out) == 4  # the four ankles
    for j in limited:
        assert m.jnt_range[j][0] <= qpos[m.jnt_qposadr[j]] <= m.jnt_range[j][1]
    assert _zero_action_steps(as_is) < 10
    assert _zero_action_steps(inside) == 100
    assert load_body(ANT).task.start_in_joint_ranges is False


# ------------------------------------------------------------------------- malformed keys
@pytest.mark.parametrize(
    ("file", "old", "new", "expected"),
    [
        (HOPPER, 'forward_joint = "rootx"', 'forward_joint = "thigh_joint"', "a slide or free"),
        (HOPPER, 'forward_joint = "rootx"', 'forward_joint = "thigh_joint"', "a hinge joint"),
        (
            ANT,
            'forward_body = "torso"',
            'forward_body = "torso"\nforward_joint = "root"',
            "task.forward_joint: expected exactly one of forward_joint",
        ),
        (ANT, 'forward_body = "torso"', 'forward_body = "trunk"', "task.forward_body"),
        (ANT, "coordinate = 2 ", "", "task.healthy[0].coordinate: expected the index 0 to 6"),
        (ANT, "coordinate = 2 ", "coordinate = 7 ", "free joint with 7 qpos coordinates"),
        (HOPPER, 'joint = "rootz"', 'joint = "rootz"\ncoordinate = 1', "an integer 0 to 0"),
        (ANT, "closed = true", 'closed = "yes"', "task.healthy[0].closed: expected true or false"),
        (ANT, 'reset_noise_qvel = "normal"', 'reset_noise_qvel = "gauss"', "'normal'"),
        (ANT, "[-1.0, 1.0]", "[1.0, -1.0]", "task.contact_force_range"),
        (
            ANT,
            "contact_forces_in_observation = true",
            "contact_forces_in_observation = 1",
            "task.contact_forces_in_observation: expected true or false",
        ),
        (HOPPER, "skip = 2", "skip = 12", "task.healthy_state.skip: expected an integer below 12"),
        (HOPPER, "skip = 2", "skip = 2\nfrom = 1", "task.healthy_state.from"),
        (
            ANT,
            "[task]\n",
            "[task]\nstart_in_joint_ranges = 1\n",
            "task.start_in_joint_ranges: expected true or false",
        ),
    ],
)
def test_malformed_task_key_names_file_key_and_expected_value(tmp_path, file, old, new, expected):
    base = file.read_text()
    assert old in base
    path = tmp_path / "bad.toml"
    path.write_text(base.replace(old, new, 1))
    with pytest.raises(BodyFileError) as err:
        load_body(path)
    assert str(path) in str(err.value) and expected in str(err.value)
