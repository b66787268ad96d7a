"""Bring your own robot: the walker example (Walker2d-v5 + examples/walker/walker.toml) and the
errors a malformed body file gets."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from helpers import MODEL_FIELDS

from coil.envs import make
from coil.markers import FeatureSelection
from coil.robots import get_robot
from coil.robots.mjcf import (
    BodyFileError,
    element_address,
    find_element,
    load_body,
    resolve_mjcf,
)

ROOT = Path(__file__).resolve().parents[1]
WALKER = ROOT / "examples" / "walker" / "walker.toml"
WALKER_XML = "gymnasium:walker2d_v5.xml"


JOINT_MARKER = {"thigh": "hip", "leg": "knee", "foot": "ankle"}  # the marker a segment hangs from


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) for i in range(count)]


def _site(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    return data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)].copy()


def _geom_end(model: mujoco.MjModel, data: mujoco.MjData, name: str, sign: float) -> np.ndarray:
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
    return data.geom_xpos[g] + sign * model.geom_size[g, 1] * axis


def test_default_walker_is_walker2d_v5():
    ours = get_robot(WALKER_XML, body=WALKER).build()
    ref = gym.make("Walker2d-v5").unwrapped.model
    obj = mujoco.mjtObj
    for kind, n in (
        (obj.mjOBJ_BODY, "nbody"),
        (obj.mjOBJ_JOINT, "njnt"),
        (obj.mjOBJ_GEOM, "ngeom"),
    ):
        assert _names(ours, kind, getattr(ours, n)) == _names(ref, kind, getattr(ref, n))
    assert ours.nu == ref.nu and ours.opt.timestep == ref.opt.timestep
    for field in MODEL_FIELDS:
        np.testing.assert_array_equal(getattr(ours, field), getattr(ref, field), err_msg=field)


def test_default_walker_steps_like_walker2d_v5():
    """Same seed, same actions: the same observations, rewards and terminations."""
    ours, ref = make(WALKER), gym.make("Walker2d-v5")
    o1, _ = ours.reset(seed=3)
    o2, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(3)
    for _ in range(200):
        action = rng.uniform(-1, 1, 6)
        o1, r1, t1, _, _ = ours.step(action)
        o2, r2, t2, _, _ = ref.step(action)
        np.testing.assert_allclose(o1, o2, atol=1e-12)
        assert r1 == pytest.approx(r2, abs=1e-12) and t1 == t2
        if t1:
            break


def _bodies() -> list[np.ndarray]:
    space = get_robot(str(WALKER)).space
    rng = np.random.default_rng(0)
    return [space.bounds[0], space.bounds[1]] + [space.sample(rng) for _ in range(4)]


@pytest.mark.parametrize("index", range(6))
def test_walker_at_bounds_and_random_bodies_steps_cleanly(index):
    xi = _bodies()[index]
    env = make(WALKER, morphology=xi)
    base = env.unwrapped
    env.reset(seed=index)
    env.action_space.seed(index)
    np.testing.assert_array_equal(base.morphology, xi)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert not info.get("diverged")
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert np.all(np.isfinite(info["features"]))
        if terminated or truncated:
            env.reset()
    assert sum(base.data.warning[w].number for w in range(len(base.data.warning))) == 0


@pytest.mark.parametrize("index", range(6))
def test_walker_segments_have_their_lengths_and_markers_sit_on_their_limbs(index):
    """Each capsule has the length ξ gives it, hangs from its joint, the next joint sits at its
    far end, the feet keep their clearance, and the markers sit at the joints and toes."""
    xi = _bodies()[index]
    robot = get_robot(str(WALKER))
    model = robot.build(xi)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    lengths = dict(zip(robot.space.names, xi, strict=True))
    for side, suffix in (("right", ""), ("left", "_left")):
        for segment, nxt in (("thigh", "leg"), ("leg", "foot"), ("foot", None)):
            geom = f"{segment}{suffix}_geom"
            g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
            assert 2 * model.geom_size[g, 1] == pytest.approx(lengths[f"{segment}_{side}"])
            start = _site(model, data, f"{side}_leg/{JOINT_MARKER[segment]}")
            ends = [_geom_end(model, data, geom, s) for s in (1.0, -1.0)]
            assert min(np.linalg.norm(e - start) for e in ends) < 1e-9  # hangs from its joint
            far = max(ends, key=lambda e: np.linalg.norm(e - start))
            if nxt is not None:
                j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{nxt}{suffix}_joint")
                np.testing.assert_allclose(data.xanchor[j], far, atol=1e-9)
            else:
                np.testing.assert_allclose(_site(model, data, f"{side}_leg/toe"), far, atol=1e-9)
    lowest = min(
        _geom_end(model, data, f"foot{s}_geom", e)[2] - 0.06 for s in ("", "_left") for e in (1, -1)
    )
    assert lowest == pytest.approx(0.04, abs=1e-9)  # Walker2d-v5's feet are 4 cm up


def test_walker_features_name_the_declared_limbs_and_marker_chains():
    env = make(WALKER)
    layout = env.unwrapped.robot.layout
    assert [limb.name for limb in layout.limbs] == ["right_leg", "left_leg"]
    assert all(limb.markers == ("hip", "knee", "ankle", "toe") for limb in layout.limbs)
    names = env.unwrapped.feature_names
    phi = FeatureSelection(markers=("knee", "toe")).names(layout)
    assert phi == tuple(
        f"{leg}/{m}/{q}/{a}"
        for leg in ("right_leg", "left_leg")
        for m in ("knee", "toe")
        for q in ("pos_norm", "vel_rel")
        for a in "xyz"
    )
    _, info = env.reset(seed=0)
    table = dict(zip(names, info["features"], strict=True))
    # pos_norm of the knee: thigh vector over the thigh's length (0.45 m), pointing down.
    assert table["right_leg/knee/pos_norm/z"] == pytest.approx(-1.0, abs=0.02)
    assert table["left_leg/toe/pos_rel/x"] == pytest.approx(0.2, abs=0.02)


def test_taller_walker_scales_its_healthy_height():
    short = make(WALKER, morphology=get_robot(str(WALKER)).space.bounds[0]).unwrapped
    tall = make(WALKER, morphology=get_robot(str(WALKER)).space.bounds[1]).unwrapped
    default = make(WALKER).unwrapped
    assert default._healthy_ranges[0][1:] == (0.8, 2.0)
    assert short._healthy_ranges[0][2] < 2.0 < tall._healthy_ranges[0][2]
    assert short.init_qpos[1] < 1.25 < tall.init_qpos[1]  # torso height at rest


def test_gymnasium_prefix_resolves_into_gymnasium_assets():
    assert resolve_mjcf(WALKER_XML).is_file()
    assert load_body(WALKER).mjcf_file == str(resolve_mjcf(WALKER_XML).resolve())


# ------------------------------------------------------------------------- malformed files
BASE = WALKER.read_text()


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('lengthen = ["thigh_geom"]', 'lengthen = ["thigh_gem"]', "parameters.thigh_right"),
        ('lengthen = ["thigh_geom"]', 'lengthen = ["thigh_geom"]\nmove = ["torso"]', ".move"),
        ('hip = "joint:thigh_joint"', 'hip = "joint:hip_joint"', "limbs.right_leg.hip"),
        ('toe = "geom:foot_geom:end"', 'toe = "site:toe"', "limbs.right_leg.toe"),
        ('toe = "geom:foot_geom:end"', 'toe = "geom:foot_geom:tip"', "geom:NAME:end"),
        ('root = "torso"', 'root = "pelvis"', "root"),
        (
            "bounds = [0.225, 0.675]\ndefault = 0.45",
            "bounds = [0.5, 0.675]\ndefault = 0.45",
            "parameters.thigh_right.default: expected a value inside bounds [0.5, 0.675]",
        ),
        ("bounds = [0.225, 0.675]", "bounds = [0.675, 0.225]", "parameters.thigh_right.bounds"),
        ("bounds = [0.225, 0.675]", "", "parameters.thigh_right.bounds"),
        ("frame_skip = 4 ", "", "frame_skip: expected an integer ≥ 1 (the key is missing)"),
        ('forward_joint = "rootx"', 'forward_joint = "x"', "task.forward_joint"),
        ('rule = "density"', 'rule = "volume"', "mass.rule"),
        ("[imitation]", "[imitaton]", "imitaton"),
        ('lengthen = ["foot_geom"]', 'lengthen = ["leg_geom"]', "no other parameter edits"),
    ],
)
def test_malformed_body_file_names_file_key_and_expected_value(tmp_path, old, new, expected):
    assert old in BASE
    text = BASE.replace(old, new, 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(BodyFileError) as err:
        load_body(path)
    assert str(path) in str(err.value) and expected in str(err.value)


def test_missing_mjcf_and_bad_toml_are_named(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace('"gymnasium:walker2d_v5.xml"', '"nowhere.xml"'))
    with pytest.raises(BodyFileError, match="mjcf: expected an MJCF file that exists"):
        load_body(path)
    path.write_text("name = ")
    with pytest.raises(BodyFileError, match="not valid TOML"):
        load_body(path)
    with pytest.raises(BodyFileError, match="no such body file"):
        load_body(tmp_path / "missing.toml")


# ------------------------------------------------------------- addresses of unnamed elements
# A leg whose bodies, geoms, joints and sites have no names but the root's.
CHAIN_XML = """<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="base" pos="0 0 1">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="sphere" size="0.1"/>
      <body pos="0.3 0 0">
        <joint type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.05"/>
        <site pos="0.2 0 0" size="0.01"/>
        <body pos="0.4 0 0">
          <joint type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.04"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
CHAIN_TOML = """name = "chain"
mjcf = "chain.xml"
frame_skip = 2
max_episode_steps = 100
root = "world/0"

[parameters.upper]
lengthen = ["base/0#0"]
move = ["base/0/0"]
bounds = [0.2, 0.8]

[parameters.lower]
lengthen = ["base/0/0#0"]
bounds = [0.1, 0.6]

[limbs.leg]
hip = "joint:base/0#0"
mid = "site:base/0#0"
knee = "joint:base/0/0#0"
toe = "geom:base/0/0#0:end"

[task]
forward_joint = "slide"
[[task.healthy]]
joint = "base/0#0"
range = [-1.0, 1.0]
"""


def _chain(tmp_path: Path, toml: str = CHAIN_TOML, xml: str = CHAIN_XML) -> Path:
    (tmp_path / "chain.xml").write_text(xml)
    path = tmp_path / "chain.toml"
    path.write_text(toml)
    return path


@pytest.mark.parametrize("model", ["chain", "gymnasium:ant.xml", WALKER_XML])
def test_every_element_is_found_again_at_its_one_address(tmp_path, model):
    """Named or not, each body, geom, joint and site has an address that leads back to it and
    to nothing else."""
    xml = _chain(tmp_path).with_name("chain.xml") if model == "chain" else resolve_mjcf(model)
    spec = mujoco.MjSpec.from_file(str(xml))
    for kind, elements in (
        ("body", spec.bodies),
        ("geom", spec.geoms),
        ("joint", spec.joints),
        ("site", spec.sites),
    ):
        addresses = [element_address(e, kind) for e in elements]
        assert len(set(addresses)) == len(addresses)
        for element, address in zip(elements, addresses, strict=True):
            assert find_element(spec, kind, address) == element
    if model == "chain":
        assert [element_address(b, "body") for b in spec.bodies] == [
            "world",
            "base",
            "base/0",
            "base/0/0",
        ]
        assert [element_address(j, "joint") for j in spec.joints] == [
            "slide",
            "base/0#0",
            "base/0/0#0",
        ]


def test_a_body_file_edits_and_marks_unnamed_elements(tmp_path):
    """Unnamed capsules get their lengths, the unnamed body below follows, markers sit on the
    unnamed joints, site and capsule end, and the task finds its unnamed joint."""
    path = _chain(tmp_path)
    body = load_body(path)
    assert body.root == "base"  # canonical: world/0 is the body named base
    assert dict(body.limbs[0][1])["toe"] == "geom:base/0/0#0:end"
    assert body.task.healthy[0].joint == "base/0#0"
    assert [p.move for p in body.parameters] == [(("base/0/0",),), ((),)]
    robot = get_robot(str(path))
    assert robot.space.default.tolist() == [0.4, 0.3]
    model = robot.build(np.array([0.7, 0.15]))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    hip, mid, knee, toe = (_site(model, data, f"leg/{m}") for m in ("hip", "mid", "knee", "toe"))
    assert np.linalg.norm(knee - hip) == pytest.approx(0.7, abs=1e-12)
    assert np.linalg.norm(toe - knee) == pytest.approx(0.15, abs=1e-12)
    np.testing.assert_allclose(mid, hip + [0.2, 0, 0], atol=1e-12)  # the site stays put
    np.testing.assert_allclose(model.geom_size[2:4, 1], [0.35, 0.075], atol=1e-12)
    assert [robot.element_id("joint", a) for a in ("slide", "base/0#0", "base/0/0#0")] == [0, 1, 2]
    site = robot.element_id("site", "base/0#0")  # after the marker added to the base
    assert mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, site) is None
    assert model.site_bodyid[site] == 2 and model.site_pos[site].tolist() == [0.2, 0, 0]
    env = make(path)
    assert env.unwrapped._healthy_ranges[0][0] == model.jnt_qposadr[1]


AMBIGUOUS_XML = CHAIN_XML.replace(
    "    </body>\n  </worldbody>",
    '      <body name="base/1"/>\n      <body name="base/0"/>\n    </body>\n  </worldbody>',
)


@pytest.mark.parametrize(
    ("old", "new", "expected"),
    [
        ('lengthen = ["base/0#0"]', 'lengthen = ["base/0#3"]', "its 1 geoms: base/0#0"),
        ('lengthen = ["base/0#0"]', 'lengthen = ["base#0"]', "capsule or cylinder geoms"),
        ('move = ["base/0/0"]', 'move = ["base/0/5"]', "its 1 child bodies: base/0/0"),
        ('move = ["base/0/0"]', 'move = ["base"]', "bodies of ['base/0#0'] (base/0/0)"),
        ('move = ["base/0/0"]', 'move = ["leg"]', "body addresses: world, base, base/0, "),
        ('root = "world/0"', 'root = "nobody/0"', "no body named 'nobody'; named bodies: "),
        ('hip = "joint:base/0#0"', 'hip = "joint:base/2#0"', "its 1 child bodies: base/0"),
        ('hip = "joint:base/0#0"', 'hip = "joint:base/0#1"', "its 1 joints: base/0#0"),
        ('mid = "site:base/0#0"', 'mid = "site:base/0/0#0"', "its 0 sites: none"),
        ('toe = "geom:base/0/0#0:end"', 'toe = "geom:base#0:end"', "capsule or cylinder"),
        ('forward_joint = "slide"', 'forward_joint = "slid"', "slide, base/0#0, base/0/0#0"),
        ('joint = "base/0#0"', 'joint = "base/0#"', "joint addresses: slide, base/0#0"),
    ],
)
def test_a_reference_to_nothing_is_an_error_naming_what_is_there(tmp_path, old, new, expected):
    assert old in CHAIN_TOML
    path = _chain(tmp_path, CHAIN_TOML.replace(old, new, 1))
    with pytest.raises(BodyFileError) as err:
        load_body(path)
    keys = {"lengthen": "parameters.upper.lengthen", "move": "parameters.upper.move"}
    key = keys.get(old.split(" ")[0])
    message = str(err.value)
    assert message.startswith(f"{path}: ") and expected in message, message
    assert key is None or f": {key}: " in message, message


def test_a_name_that_is_another_elements_path_is_ambiguous(tmp_path):
    """``base/0`` names the base's third child and is the path of its first: an error; a name
    that is no valid path (``base/1``: the base's second child) is just a name."""
    spec = mujoco.MjSpec.from_string(AMBIGUOUS_XML)
    assert element_address(find_element(spec, "body", "base/1"), "body") == "base/1"
    path = _chain(
        tmp_path, CHAIN_TOML.replace('root = "world/0"', 'root = "base/1"'), AMBIGUOUS_XML
    )
    with pytest.raises(
        BodyFileError, match="parameters.upper.lengthen: expected one body, not two"
    ):
        load_body(path)
    path.write_text(CHAIN_TOML.replace('root = "world/0"', 'root = "base/0"'))
    with pytest.raises(BodyFileError, match=r"root: expected one body, not two.*got 'base/0'"):
        load_body(path)
