"""Marker geometry and the shared feature space."""

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from coil.demos.format import Demonstrations
from coil.envs import register_envs
from coil.markers import (
    FeatureSelection,
    MarkerReader,
    column_indices,
    feature_names,
    is_position,
)
from coil.metrics import feature_columns
from coil.robots import ROBOTS, get_robot

ROOT = Path(__file__).resolve().parents[1]

register_envs()  # the coil/... ids used by gym.make below


def _features_at_zero(robot, xi=None):
    """Feature dict of the body at qpos = 0 (all joint angles zero), at rest."""
    model = robot.build(xi)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    reader = MarkerReader(model, robot.layout)
    return model, data, dict(zip(reader.names, reader.read(data), strict=True))


def _vec(features, prefix):
    return np.array([features[f"{prefix}/{a}"] for a in "xyz"])


@pytest.mark.parametrize("name", ["cheetah3", "cheetah2"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tip_is_sum_of_segment_vectors(name, seed):
    robot = get_robot(name)
    xi = robot.space.sample(np.random.default_rng(seed))
    model, _, f = _features_at_zero(robot, xi)
    for leg, segments in (("back", ("bshin", "bfoot")), ("front", ("fshin", "ffoot"))):
        last = segments[-1]
        children = [
            s for s in segments if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, s) >= 0
        ]
        # hip -> child bodies (segment vectors of thigh[, shin]) -> tip offset in the foot.
        total = sum(model.body(c).pos for c in children)
        total = total + model.site(f"{leg}/tip").pos
        np.testing.assert_allclose(_vec(f, f"{leg}/tip/pos_rel"), total, atol=1e-12)
        assert last in children


def test_zero_shin_collapses_knee_and_ankle():
    robot = get_robot("cheetah3")
    xi = robot.space.default.copy()
    xi[robot.space.names.index("bshin")] = 1e-6
    xi[robot.space.names.index("fshin")] = 1e-6
    env = gym.make("coil/Cheetah3-v0", morphology=xi)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    names = env.unwrapped.feature_names
    for _ in range(50):
        *_, info = env.step(rng.uniform(-1, 1, 6))
        f = dict(zip(names, info["features"], strict=True))
        for leg in ("back", "front"):
            gap = _vec(f, f"{leg}/knee/pos_abs") - _vec(f, f"{leg}/ankle/pos_abs")
            assert np.linalg.norm(gap) < 1e-5


def test_two_and_three_segment_features_line_up():
    selection = FeatureSelection(markers=("knee", "tip"))
    names3 = selection.names(get_robot("cheetah3").layout)
    names2 = selection.names(get_robot("cheetah2").layout)
    assert names3 == names2
    assert len(names3) == 2 * 2 * 2 * 3  # legs × markers × (pos, vel) × xyz
    assert all("/pos_norm/" in n or "/vel_rel/" in n for n in names3)
    with pytest.raises(ValueError, match="'ankle' is not on limb"):
        FeatureSelection(markers=("ankle",)).names(get_robot("cheetah2").layout)


def test_norm_divides_by_cumulative_length():
    robot = get_robot("cheetah3")
    _, data, f = _features_at_zero(robot)
    # At the reference pose the knee is one thigh-segment away from the hip.
    knee_rel = _vec(f, "back/knee/pos_rel")
    np.testing.assert_allclose(np.linalg.norm(_vec(f, "back/knee/pos_norm")), 1.0, atol=1e-12)
    assert np.linalg.norm(knee_rel) > 0.2


def test_velocities_match_mujoco():
    env = gym.make("coil/Cheetah3-v0")
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(20):
        *_, info = env.step(rng.uniform(-1, 1, 6))
    model, data = env.unwrapped.model, env.unwrapped.data
    f = dict(zip(env.unwrapped.feature_names, info["features"], strict=True))
    for site in ("back/tip", "front/knee"):
        res = np.zeros(6)
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, sid, res, 0)
        np.testing.assert_allclose(_vec(f, f"{site}/vel_abs"), res[3:], atol=1e-10)
        np.testing.assert_allclose(_vec(f, f"{site}/pos_abs"), data.site_xpos[sid], atol=1e-12)


def test_feature_table_names_are_stable():
    names = feature_names(get_robot("cheetah2").layout)
    assert names[:3] == ("back/knee/pos_abs/x", "back/knee/pos_abs/y", "back/knee/pos_abs/z")
    assert names[-3:] == ("torso/root/vel_abs/x", "torso/root/vel_abs/y", "torso/root/vel_abs/z")
    assert len(names) == 2 * 2 * 5 * 3 + 3
    with pytest.raises(KeyError, match="not in the feature table"):
        column_indices(names, ["back/ankle/pos_abs/x"])


def test_default_lengths_are_halfcheetah_v5s():
    """The defaults against Gymnasium's own model (not the dict they are built from): the
    capsule half-lengths of HalfCheetah-v5's leg geoms, and the default cheetah3 body's."""
    reference = gym.make("HalfCheetah-v5").unwrapped.model
    built = get_robot("cheetah3").build(None)
    space = get_robot("cheetah3").space
    assert space.names == ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")
    for name, default in zip(space.names, space.defaults, strict=True):
        for model in (reference, built):
            geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CAPSULE
            assert model.geom_size[geom][1] == pytest.approx(default, abs=1e-12), name


def test_is_position_is_the_one_predicate_and_names_every_position_column():
    """Every name the package produces (each robot's table, the walker's, the shipped
    demonstrations) is ``limb/marker/quantity/axis``; exactly those whose quantity is a position
    count, and the distance's default columns are those."""
    tables = [feature_names(get_robot(name).layout) for name in ROBOTS]
    tables.append(feature_names(get_robot(str(ROOT / "examples/walker/walker.toml")).layout))
    tables += [
        Demonstrations.load(path).feature_names
        for path in sorted((ROOT / "coil/data/demos").glob("*.npz"))
    ]
    for names in tables:
        assert all(len(n.split("/")) == 4 for n in names)
        expected = [
            i for i, n in enumerate(names) if n.split("/")[2] in ("pos_abs", "pos_rel", "pos_norm")
        ]
        assert [i for i, n in enumerate(names) if is_position(n)] == expected
        np.testing.assert_array_equal(feature_columns(len(names), names), expected)
    assert is_position("torso/head/pos_rel/z")
    for name in ("torso/root/vel_abs/x", "back/knee/pos_norm", "pos", "a/b/pos_abs/x/y"):
        assert not is_position(name), name
