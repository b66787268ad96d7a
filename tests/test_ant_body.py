"""Ant-v5 as a body file (examples/ant/ant.toml): every segment has the length ξ gives it, what
hangs below a segment moves with it and nothing else does, and the default body is Ant-v5's.

Ant-v5's lower-leg bodies have no names; before body files could address unnamed elements, a
lengthened upper leg moved the first unnamed body in the file (another leg's knee) instead of its
own (issue 26).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import MODEL_FIELDS

from coil.robots import get_robot

ROOT = Path(__file__).resolve().parents[1]
ANT = ROOT / "examples" / "ant" / "ant.toml"
LEGS = {  # parameter prefix: (hip segment geom, upper geom, lower geom, hip joint, knee joint)
    "front_left": ("aux_1_geom", "left_leg_geom", "left_ankle_geom", "hip_1", "ankle_1"),
    "front_right": ("aux_2_geom", "right_leg_geom", "right_ankle_geom", "hip_2", "ankle_2"),
    "back": ("aux_3_geom", "back_leg_geom", "third_ankle_geom", "hip_3", "ankle_3"),
    "right_back": ("aux_4_geom", "rightback_leg_geom", "fourth_ankle_geom", "hip_4", "ankle_4"),
}
SEGMENTS = ("hip", "upper", "lower")
OBJ = mujoco.mjtObj


def _robot():
    return get_robot(str(ANT))


def _draws() -> list[np.ndarray]:
    space = _robot().space
    rng = np.random.default_rng(26)
    return [space.bounds[0], space.bounds[1]] + [space.sample(rng) for _ in range(6)]


def _posed(xi: np.ndarray) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = _robot().build(xi)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return model, data


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    assert i >= 0, name
    return i


def _far_end_local(model: mujoco.MjModel, g: int) -> np.ndarray:
    """The capsule end away from its body's origin, in the body's frame."""
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), model.geom_quat[g])
    ends = [model.geom_pos[g] + s * model.geom_size[g, 1] * axis for s in (1.0, -1.0)]
    return max(ends, key=np.linalg.norm)


def test_ant_has_twelve_segment_lengths_defaulting_to_ant_v5s():
    robot = _robot()
    assert robot.space.names == tuple(f"{leg}_{s}" for leg in LEGS for s in SEGMENTS)
    reference = gym.make("Ant-v5").unwrapped.model
    for leg, geoms in LEGS.items():
        for segment, geom in zip(SEGMENTS, geoms, strict=False):
            g = _id(reference, OBJ.mjOBJ_GEOM, geom)
            assert robot.space.default[robot.space.names.index(f"{leg}_{segment}")] == (
                2 * reference.geom_size[g, 1]
            )


def test_default_ant_is_ant_v5():
    ours = _robot().build()
    ref = gym.make("Ant-v5").unwrapped.model
    for kind, n in (
        (OBJ.mjOBJ_BODY, "nbody"),
        (OBJ.mjOBJ_JOINT, "njnt"),
        (OBJ.mjOBJ_GEOM, "ngeom"),
    ):
        names = [mujoco.mj_id2name(ours, kind, i) for i in range(getattr(ours, n))]
        assert names == [mujoco.mj_id2name(ref, kind, i) for i in range(getattr(ref, n))]
    assert ours.nu == ref.nu and ours.opt.timestep == ref.opt.timestep
    assert ours.nsite == ref.nsite + 4 * 4 + 1  # four markers per leg and torso/root
    for field in (*MODEL_FIELDS, "body_parentid", "geom_bodyid", "jnt_bodyid", "actuator_trnid"):
        np.testing.assert_array_equal(getattr(ours, field), getattr(ref, field), err_msg=field)


@pytest.mark.parametrize("index", range(8))
def test_every_segment_has_its_length_and_what_hangs_below_follows(index):
    """At the box's corners and six random bodies: each segment's capsule is ξ long (geom size
    and the distance between the joints or markers it joins), starts where its parent segment
    ends, keeps Ant-v5's direction, and the child body sits at its far end."""
    xi = _draws()[index]
    model, data = _posed(xi)
    default, _ = _posed(_robot().space.default)
    lengths = dict(zip(_robot().space.names, xi, strict=True))
    for leg, (hip_g, upper_g, lower_g, hip_j, knee_j) in LEGS.items():
        torso = data.xpos[_id(model, OBJ.mjOBJ_BODY, "torso")]
        hip = data.xanchor[_id(model, OBJ.mjOBJ_JOINT, hip_j)]
        knee = data.xanchor[_id(model, OBJ.mjOBJ_JOINT, knee_j)]
        foot = data.site_xpos[_id(model, OBJ.mjOBJ_SITE, f"{leg}_leg/foot")]
        base = data.site_xpos[_id(model, OBJ.mjOBJ_SITE, f"{leg}_leg/base")]
        np.testing.assert_allclose(base, torso, atol=1e-12)
        joints = {"hip": (torso, hip), "upper": (hip, knee), "lower": (knee, foot)}
        for segment, geom in zip(SEGMENTS, (hip_g, upper_g, lower_g), strict=True):
            want = lengths[f"{leg}_{segment}"]
            g = _id(model, OBJ.mjOBJ_GEOM, geom)
            assert 2 * model.geom_size[g, 1] == pytest.approx(want, abs=1e-9)
            start, end = joints[segment]
            assert np.linalg.norm(end - start) == pytest.approx(want, abs=1e-9)
            np.testing.assert_allclose(data.geom_xpos[g], (start + end) / 2, atol=1e-9)
            np.testing.assert_allclose(model.geom_quat[g], default.geom_quat[g], atol=1e-12)
            body = model.geom_bodyid[g]
            children = [b for b in range(model.nbody) if model.body_parentid[b] == body and b]
            assert len(children) == (0 if segment == "lower" else 1)
            for child in children:
                np.testing.assert_allclose(
                    model.body_pos[child], _far_end_local(model, g), atol=1e-9
                )


def _subtree(model: mujoco.MjModel, top: int) -> set[int]:
    below = {top}
    for b in range(top + 1, model.nbody):  # parents come before their children
        if model.body_parentid[b] in below:
            below.add(b)
    return below


@pytest.mark.parametrize("name", [f"{leg}_{s}" for leg in LEGS for s in SEGMENTS])
def test_one_segment_moves_exactly_the_bodies_below_it(name):
    """Lengthening one segment moves its child body and everything under it by the length
    gained along the segment, and no other body (the bug moved another leg's lower leg)."""
    robot = _robot()
    i = robot.space.names.index(name)
    xi = robot.space.default.copy()
    xi[i] = robot.space.upper[i]
    default, d0 = _posed(robot.space.default)
    model, d1 = _posed(xi)
    leg, segment = name.rsplit("_", 1)
    g = _id(model, OBJ.mjOBJ_GEOM, LEGS[leg][SEGMENTS.index(segment)])
    axis = d0.geom_xmat[g].reshape(3, 3)[:, 2]
    gained = abs(xi[i] - robot.space.default[i])
    children = [b for b in range(model.nbody) if model.body_parentid[b] == model.geom_bodyid[g]]
    moved = set().union(*(_subtree(model, c) for c in children)) if children else set()
    assert len(moved) == {"hip": 2, "upper": 1, "lower": 0}[segment]
    for b in range(model.nbody):
        shift = d1.xpos[b] - d0.xpos[b]
        if b in moved:
            assert np.linalg.norm(shift) == pytest.approx(gained, abs=1e-9)
            assert abs(abs(shift @ axis) - gained) < 1e-9  # along the segment
        else:
            np.testing.assert_allclose(shift, 0.0, atol=1e-12, err_msg=str(b))


def test_issue_26_front_right_upper_leg():
    """The issue's numbers: front_right_upper = 0.35 puts that knee 0.35 m from its hip; the
    other knees stay 0.2828 m from theirs."""
    robot = _robot()
    xi = robot.space.default.copy()
    xi[robot.space.names.index("front_right_upper")] = 0.35
    model, data = _posed(xi)
    for leg, (*_, hip_j, knee_j) in LEGS.items():
        hip = data.xanchor[_id(model, OBJ.mjOBJ_JOINT, hip_j)]
        knee = data.xanchor[_id(model, OBJ.mjOBJ_JOINT, knee_j)]
        want = 0.35 if leg == "front_right" else 0.2 * np.sqrt(2)
        assert np.linalg.norm(knee - hip) == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("index", [1, 2])
def test_ant_masses_follow_the_geometry(index):
    """Density rule (Ant-v5's 5 kg/m³): each segment's body weighs ρ·π r² (L + 4r/3) at its new
    length L, the torso keeps its mass."""
    xi = _draws()[index]
    model, _ = _posed(xi)
    default, _ = _posed(_robot().space.default)
    torso = _id(model, OBJ.mjOBJ_BODY, "torso")
    assert model.body_mass[torso] == default.body_mass[torso]
    lengths = dict(zip(_robot().space.names, xi, strict=True))
    for leg, geoms in LEGS.items():
        for segment, geom in zip(SEGMENTS, geoms, strict=False):
            g = _id(model, OBJ.mjOBJ_GEOM, geom)
            r, length = 0.08, lengths[f"{leg}_{segment}"]
            want = 5.0 * np.pi * r**2 * (length + 4 * r / 3)
            assert model.body_mass[model.geom_bodyid[g]] == pytest.approx(want, rel=1e-9)
