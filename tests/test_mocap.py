"""CMU mocap pipeline: parsers, forward kinematics, retargeting, resampling, presets, commands.

Small synthetic skeletons and motions are written by the tests. Real CMU files come from
``tests/fixtures/cmu`` (whole skeletons, the first frames of three trials: every clone has them);
where the raw files are present (``shared/data/cmu-mocap`` beside the repository) the same tests
also run on the whole trials, with the checks only a whole trial allows.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from coil.cli import main as coil_main
from coil.demos.format import Demonstrations
from coil.demos.mocap import (
    ENV_VAR,
    MocapFormatError,
    build_preset,
    find_preset_files,
    forward_kinematics,
    from_files,
    limb_lengths,
    parse_amc,
    parse_asf,
    reference_pose,
    resample,
    retarget,
)
from coil.demos.mocap.kinematics import CMU_TO_WORLD
from coil.demos.mocap.resample import lowpass, target_times
from coil.demos.plot import draw, show
from coil.markers import feature_names
from coil.robots.cheetah import Cheetah3
from coil.robots.humanoid import Humanoid

CMU_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu-mocap"
FIXTURE_DIR = Path(__file__).resolve().parent / "fixtures" / "cmu"
INCH = 0.0254

CHAIN_ASF = """\
# a three-bone chain written by the test
:version 1.10
:name chain
:units
  mass 1.0
  length {length}
  angle {angle}
:documentation
  free text, # with a comment
:root
  order TX TY TZ RX RY RZ
  axis XYZ
  position 0 0 0
  orientation 0 0 0
:bonedata
  begin
    id 1
    name a
    direction 0 1 0
    length 10
    axis 0 0 0 XYZ
    dof rz
    limits (-180 180)
  end
  begin
    id 2
    name b
    direction 1 0 0   # unit vector along x
    length 5
    axis 0 0 {quarter} XYZ
    dof rx ry
    limits (-170 170)
           (-160 160)
  end
  begin
    id 3
    name c
    direction 0 0 1
    length 2
    axis 0 0 0 ZYX
  end
:hierarchy
  begin
    root a
    a b
    b c
  end
"""

CHAIN_AMC = """\
#!OML:ASF chain.asf
:FULLY-SPECIFIED
:{unit}
1
root 1 2 3 0 0 0
a {quarter}
b 0 0
2
root 0 0 0 0 {quarter} 0
a 0
b {quarter} 0
3
root 0 0 0 0 0 0
a 0
b {quarter} {quarter}
"""

# Bone ends of the chain, in skeleton units and the skeleton's own (y-up) frame, worked by hand:
# frame 1: a = Rz(90°)(0,10,0) from (1,2,3); b keeps a's rotation; c likewise.
# frame 2: root Ry(90°); b's local rotation is Rz90·Rx90·Rz90⁻¹ = Ry(90°), so b is at Ry(180°).
# frame 3: b's local rotation is Rz90·(Ry90·Rx90)·Rz90⁻¹ = Rx(-90°)·Ry(90°).
CHAIN_ENDS = {
    "root": [(1, 2, 3), (0, 0, 0), (0, 0, 0)],
    "a": [(-9, 2, 3), (0, 10, 0), (0, 10, 0)],
    "b": [(-9, 7, 3), (-5, 10, 0), (0, 5, 0)],
    "c": [(-9, 7, 5), (-5, 10, -2), (2, 5, 0)],
}


def chain_texts(length: float = 1.0, radians: bool = False) -> tuple[str, str]:
    quarter = f"{np.pi / 2!r}" if radians else "90"
    asf = CHAIN_ASF.format(length=length, angle="rad" if radians else "deg", quarter=quarter)
    amc = CHAIN_AMC.format(unit="RADIANS" if radians else "DEGREES", quarter=quarter)
    return asf, amc


def write(path: Path, text: str, crlf: bool = False) -> Path:
    path.write_bytes(text.replace("\n", "\r\n" if crlf else "\n").encode())
    return path


def edit(text: str, old: str, new: str | None, occurrence: int = 0) -> tuple[str, int]:
    """Replace (or delete, ``new=None``) the ``occurrence``-th line equal to ``old``.

    Returns the new text and the 1-based number of that line.
    """
    lines = text.split("\n")
    hits = [i for i, line in enumerate(lines) if line == old]
    i = hits[occurrence]
    if new is None:
        del lines[i]
    else:
        lines[i] = new
    return "\n".join(lines), i + 1


def world(points_in_units, metres_per_unit: float) -> np.ndarray:
    return np.asarray(points_in_units, dtype=np.float64) @ CMU_TO_WORLD.T * metres_per_unit


@dataclass(frozen=True)
class Source:
    """A folder of real CMU files and how many 120 Hz frames its trials have."""

    root: Path
    frames: dict[str, int]

    @property
    def full(self) -> bool:
        return self.root == CMU_DIR

    def resampled(self, trial: str) -> int:
        return len(target_times(self.frames[trial], 1 / 120, 0.015))


FIXTURE = Source(FIXTURE_DIR, {"07_01": 16, "07_09": 16, "35_17": 8})
FULL = Source(CMU_DIR, {"07_01": 316, "07_09": 306, "35_17": 167})
# The whole-trial variants exist only where the raw files do (not collected, so not skipped).
SOURCES = [pytest.param(FIXTURE, id="fixture")] + (
    [pytest.param(FULL, id="full")] if CMU_DIR.is_dir() else []
)


@pytest.fixture(scope="module", params=SOURCES)
def source(request) -> Source:
    return request.param


@pytest.fixture(scope="module")
def walk(source):
    """07.asf with 07_01.amc parsed once, its retargeted features, and the source."""
    skeleton = parse_asf(source.root / "07.asf")
    motion = parse_amc(source.root / "07_01.amc", skeleton)
    return skeleton, motion, retarget(skeleton, motion), source


# ----- parsers -------------------------------------------------------------------------------
def test_chain_parses_units_dofs_limits_hierarchy(tmp_path):
    asf, _ = chain_texts(length=0.45)
    skeleton = parse_asf(write(tmp_path / "chain.asf", asf))
    assert skeleton.length_unit == 0.45 and skeleton.mass == 1.0 and skeleton.angle_unit == "deg"
    assert skeleton.metres_per_unit == pytest.approx(INCH / 0.45, rel=1e-15)
    assert skeleton.root_order == ("TX", "TY", "TZ", "RX", "RY", "RZ")
    assert skeleton.root_axis_order == "XYZ"
    assert list(skeleton.bones) == ["a", "b", "c"]
    b = skeleton.bones["b"]
    assert b.dofs == ("rx", "ry") and b.length == 5 and b.axis_order == "XYZ"
    np.testing.assert_allclose(b.axis, [0, 0, np.pi / 2])
    np.testing.assert_allclose(b.limits, np.radians([[-170, 170], [-160, 160]]))
    assert skeleton.bones["c"].dofs == () and skeleton.bones["c"].axis_order == "ZYX"
    assert skeleton.children == {"root": ("a",), "a": ("b",), "b": ("c",)}
    assert list(skeleton.order()) == ["a", "b", "c"]


@pytest.mark.parametrize("crlf", [False, True])
def test_chain_motion_lf_and_crlf(tmp_path, crlf):
    asf, amc = chain_texts()
    skeleton = parse_asf(write(tmp_path / "chain.asf", asf, crlf))
    motion = parse_amc(write(tmp_path / "chain.amc", amc, crlf), skeleton)
    np.testing.assert_array_equal(motion.frames, [1, 2, 3])
    np.testing.assert_array_equal(motion.values["b"], [[0, 0], [90, 0], [90, 90]])
    assert motion.angle_unit == "deg" and "c" not in motion.values


# (old line, new line or None to delete, occurrence, expected message fragment)
ASF_ERRORS = {
    "unknown bone": ("    b c", "    b d", 0, "unknown bone 'd'"),
    "wrong count": ("    direction 0 0 1", "    direction 0 0", 0, "expected 3 numbers"),
    "non-numeric": ("    length 5", "    length five", 0, "expected a number"),
    "bad unit": ("  mass 1.0", "  weight 1.0", 0, "unknown unit 'weight'"),
    "bad angle unit": ("  angle deg", "  angle grad", 0, "expected deg or rad"),
    "bad order": ("    axis 0 0 0 ZYX", "    axis 0 0 0 ZYY", 0, "permutation of XYZ"),
    "missing field": ("    axis 0 0 0 XYZ", None, 0, "no 'axis'"),
    "translation dof": ("    dof rz", "    dof tx", 0, "only rotation dofs"),
    "limits count": ("           (-160 160)", None, 0, "1 limits for 2 dofs"),
    "two parents": ("    a b", "    a b c", 0, "has two parents"),
    "unknown section": (":documentation", ":comments", 0, "unknown section"),
    "stray end": ("  end", "  ned", 0, "expected 'end'"),
}


@pytest.mark.parametrize("case", sorted(ASF_ERRORS))
def test_asf_errors_name_file_and_line(tmp_path, case):
    old, new, occurrence, fragment = ASF_ERRORS[case]
    text, line = edit(chain_texts()[0], old, new, occurrence)
    path = write(tmp_path / "bad.asf", text)
    with pytest.raises(MocapFormatError, match=re.escape(fragment)) as info:
        parse_asf(path)
    if case == "missing field":
        line = 16  # reported on the 'begin' of the bone that lacks it
    elif case == "stray end":
        line = 25  # where the next bone begins instead
    elif case == "two parents":
        line = 46  # c's second parent is found on b's line
    elif case == "limits count":
        line = 32  # the 'limits' line, now with one pair
    assert str(info.value).startswith(f"{path}:{line}: "), str(info.value)
    assert info.value.line == line


def test_asf_missing_section_and_non_text(tmp_path):
    asf = chain_texts()[0]
    cut = asf[: asf.index(":hierarchy")]
    path = write(tmp_path / "cut.asf", cut)
    with pytest.raises(MocapFormatError, match="missing section.*:hierarchy") as info:
        parse_asf(path)
    assert info.value.line == cut.count("\n")  # the last line with content
    raw = asf.replace("    length 5", "    length \xff5").encode("latin-1")
    (tmp_path / "bytes.asf").write_bytes(raw)
    _, line = edit(asf, "    length 5", "x")
    with pytest.raises(MocapFormatError, match=f":{line}: byte 0xff is not text"):
        parse_asf(tmp_path / "bytes.asf")


AMC_ERRORS = {
    "unknown bone": ("a 0", "q 0", 1, "'q' is not a bone of"),
    "wrong count": ("b 0 0", "b 0", 0, "b has 1 values, expected 2"),
    "non-numeric": ("a 90", "a ninety", 0, "expected a number"),
    "non-finite": ("a 90", "a 1e999", 0, "out of range"),
    "out of order": ("3", "4", 0, "frame number 4 after 2, expected 3"),
    "bone without dof": ("a 90", "c 1", 0, "'c' has no degrees of freedom"),
    "duplicate bone": ("b 0 0", "a 0", 0, "bone 'a' given twice"),
    "before first frame": ("1", None, 0, "expected a frame number"),
    "no full spec": (":FULLY-SPECIFIED", None, 0, "expected the header :FULLY-SPECIFIED"),
    "unknown header": (":DEGREES", ":DEGREEZ", 0, "unknown header keyword"),
    "late header": ("2", ":DEGREES", 0, "after the frames began"),
}


@pytest.mark.parametrize("case", sorted(AMC_ERRORS))
def test_amc_errors_name_file_and_line(tmp_path, case):
    asf, amc = chain_texts()
    skeleton = parse_asf(write(tmp_path / "chain.asf", asf))
    old, new, occurrence, fragment = AMC_ERRORS[case]
    text, line = edit(amc, old, new, occurrence)
    if case == "before first frame":
        line = 4  # 'root ...' is now the first data line
    if case == "no full spec":
        line = 3  # the first frame number, where the keyword was still expected
    path = write(tmp_path / "bad.amc", text)
    with pytest.raises(MocapFormatError, match=re.escape(fragment)) as info:
        parse_amc(path, skeleton)
    assert str(info.value).startswith(f"{path}:{line}: "), str(info.value)


def test_amc_missing_frame_truncation_and_empty(tmp_path):
    asf, amc = chain_texts()
    skeleton = parse_asf(write(tmp_path / "chain.asf", asf))
    lines = amc.split("\n")
    gap = "\n".join(lines[:7] + lines[11:])  # frame 2 removed entirely
    with pytest.raises(MocapFormatError, match=r"bad\.amc:8: frame number 3 after 1, expected 2"):
        parse_amc(write(tmp_path / "bad.amc", gap), skeleton)
    truncated = amc[: amc.rindex("b 90 90")]  # the last frame lacks b
    with pytest.raises(MocapFormatError, match=r":14: frame 3 \(line 12\) lacks bone\(s\) b"):
        parse_amc(write(tmp_path / "bad.amc", truncated), skeleton)
    with pytest.raises(MocapFormatError, match=r":3: no frames"):
        parse_amc(write(tmp_path / "bad.amc", "\n".join(lines[:3])), skeleton)


def test_real_skeleton_and_crlf_files(source):
    skeleton = parse_asf(source.root / "07.asf")
    assert skeleton.length_unit == 0.45 and skeleton.angle_unit == "deg"
    assert len(skeleton.bones) == 30
    assert skeleton.children["root"] == ("lhipjoint", "rhipjoint", "lowerback")
    assert skeleton.bones["lfemur"].dofs == ("rx", "ry", "rz")
    np.testing.assert_allclose(skeleton.bones["ltibia"].limits, np.radians([[-10, 170]]))
    assert b"\r\n" in (source.root / "35_17.amc").read_bytes()
    jog = parse_asf(source.root / "35.asf")  # CRLF line ends
    motion = parse_amc(source.root / "35_17.amc", jog)
    n = source.frames["35_17"]
    assert motion.num_frames == n and motion.values["root"].shape == (n, 6)


# ----- forward kinematics ---------------------------------------------------------------------
@pytest.mark.parametrize(("length", "radians"), [(1.0, False), (0.45, False), (1.0, True)])
def test_fk_exact_on_chain(tmp_path, length, radians):
    asf, amc = chain_texts(length, radians)
    skeleton = parse_asf(write(tmp_path / "chain.asf", asf))
    pose = forward_kinematics(skeleton, parse_amc(write(tmp_path / "chain.amc", amc), skeleton))
    metres = INCH / length
    for bone, ends in CHAIN_ENDS.items():
        np.testing.assert_allclose(
            pose.end(bone), world(ends, metres), rtol=0, atol=1e-9, err_msg=bone
        )
    np.testing.assert_allclose(pose.start("b"), pose.end("a"), rtol=0, atol=0)
    np.testing.assert_allclose(world([(0, 0, 1)], 1.0), [[1, 0, 0]])  # CMU z is world x
    np.testing.assert_allclose(world([(0, 1, 0)], 1.0), [[0, 0, 1]])  # CMU y (up) is world z


def test_bone_lengths_constant_on_real_walk(walk):
    skeleton, motion, _, source = walk
    pose = forward_kinematics(skeleton, motion)
    assert pose.num_frames == motion.num_frames == source.frames["07_01"]
    for name, bone in skeleton.bones.items():
        lengths = np.linalg.norm(pose.end(name) - pose.start(name), axis=1)
        expected = bone.length * skeleton.metres_per_unit
        np.testing.assert_allclose(lengths, expected, rtol=1e-9, atol=1e-12, err_msg=name)


# ----- retargeting ----------------------------------------------------------------------------
def column(names, features, name) -> np.ndarray:
    return features[:, names.index(name)]


def test_retarget_walk_matches_humanoid_features(walk):
    skeleton, motion, features, source = walk
    layout = Humanoid().layout
    names = feature_names(layout)
    assert features.shape == (source.resampled("07_01"), len(names))
    assert len(names) == 126 and np.all(np.isfinite(features))
    # Forward along +x at a walking pace, little sideways drift.
    vx = column(names, features, "torso/root/vel_abs/x")
    vy = column(names, features, "torso/root/vel_abs/y")
    assert vx.mean() > 0.5 and abs(vy.mean()) < 0.2 * vx.mean()
    # Left is +y: the left hip (knee pos_abs - pos_rel) lies left of the right one.
    hip_y = {
        s: column(names, features, f"{s}_leg/knee/pos_abs/y")
        - column(names, features, f"{s}_leg/knee/pos_rel/y")
        for s in ("left", "right")
    }
    assert np.all(hip_y["left"] > hip_y["right"])
    # Up is +z: the head above the torso root.
    assert column(names, features, "torso/head/pos_rel/z").min() > 0.15
    if source.full:
        assert features.shape[0] == 176
        # Feet alternate: which foot is ahead changes at every step (07_01 has ~5 steps).
        ahead = np.sign(
            column(names, features, "left_leg/foot/pos_abs/x")
            - column(names, features, "right_leg/foot/pos_abs/x")
        )
        assert np.count_nonzero(np.diff(ahead)) >= 3
        # The feet touch the floor at some point of the trial.
        assert column(names, features, "left_leg/foot/pos_abs/z").min() < 0.1


def test_pos_norm_uses_the_humans_own_limb_lengths(walk):
    skeleton, _, features, _ = walk
    names = feature_names(Humanoid().layout)
    lengths = limb_lengths(skeleton)
    unit = skeleton.metres_per_unit
    femur, tibia = (skeleton.bones[b].length * unit for b in ("lfemur", "ltibia"))
    assert lengths["left_leg/knee"] == pytest.approx(femur, rel=1e-12)
    assert lengths["left_leg/foot"] == pytest.approx(femur + tibia, rel=1e-12)
    for site, length in lengths.items():
        for axis in "xyz":
            np.testing.assert_allclose(
                column(names, features, f"{site}/pos_norm/{axis}"),
                column(names, features, f"{site}/pos_rel/{axis}") / length,
                rtol=1e-12,
            )
    pose = reference_pose(skeleton)
    assert pose.num_frames == 1


def test_retarget_needs_the_cmu_bones(tmp_path):
    asf, amc = chain_texts()
    skeleton = parse_asf(write(tmp_path / "chain.asf", asf))
    with pytest.raises(ValueError, match="lacks the CMU bone"):
        retarget(skeleton, parse_amc(write(tmp_path / "chain.amc", amc), skeleton))


def test_scale_multiplies_positions_not_pos_norm(walk):
    skeleton, motion, features, _ = walk
    names = feature_names(Humanoid().layout)
    scaled = retarget(skeleton, motion, scale=2.0)
    for name in ("left_leg/foot/pos_rel/x", "torso/root/vel_abs/x", "right_arm/hand/pos_abs/z"):
        np.testing.assert_allclose(
            column(names, scaled, name), 2 * column(names, features, name), rtol=1e-9, atol=1e-12
        )
    np.testing.assert_allclose(
        column(names, scaled, "left_leg/foot/pos_norm/z"),
        column(names, features, "left_leg/foot/pos_norm/z"),
        atol=1e-12,
    )


# ----- resampling -----------------------------------------------------------------------------
def test_resample_grid_and_derivative_on_smooth_signal():
    t = np.arange(241) / 120.0  # 2 s at 120 Hz
    pos, vel = resample(np.sin(3 * t)[:, None], 1 / 120, 0.015)
    grid = target_times(241, 1 / 120, 0.015)
    assert len(grid) == 134 and grid[-1] == pytest.approx(1.995)
    np.testing.assert_allclose(pos[:, 0], np.sin(3 * grid), atol=1e-5)
    # PCHIP sets the slope to zero at a sample that is a local extremum: within 2 % of the peak.
    np.testing.assert_allclose(vel[:, 0], 3 * np.cos(3 * grid), atol=0.02 * 3)


def test_resampled_velocities_integrate_to_positions(walk):
    """Stated tolerance: trapezoid steps within 1 mm, the whole trial within 5 mm (07_01)."""
    _, _, features, _ = walk
    names = feature_names(Humanoid().layout)
    dt = 0.015
    pos_cols = [i for i, n in enumerate(names) if "/pos_abs/" in n]
    vel_cols = [names.index(names[i].replace("/pos_abs/", "/vel_abs/")) for i in pos_cols]
    pos, vel = features[:, pos_cols], features[:, vel_cols]
    steps = np.diff(pos, axis=0) - dt * 0.5 * (vel[1:] + vel[:-1])
    assert np.abs(steps).max() < 1e-3
    integrated = pos[0] + cumulative_trapezoid(vel, dx=dt, axis=0, initial=0)
    assert np.abs(integrated - pos).max() < 5e-3


def test_lowpass_keeps_slow_motion_and_short_clips():
    t = np.arange(240) / 120.0
    slow = np.sin(2 * np.pi * 1.0 * t)
    noisy = slow + 0.01 * np.sin(2 * np.pi * 50 * t)
    np.testing.assert_allclose(lowpass(noisy, 120.0, 10.0)[20:-20], slow[20:-20], atol=2e-3)
    assert lowpass(np.zeros((3, 2)), 120.0).shape == (3, 2)
    with pytest.raises(ValueError, match="cutoff"):
        lowpass(noisy, 120.0, 70.0)


# ----- presets --------------------------------------------------------------------------------
def test_preset_matches_exact_names_and_reports_missing(tmp_path):
    for name in (
        "10.asf",
        "10_01.amc",
        "10_03.amc",
        "1.asf",
        "01_01.amc",
        "110_01.amc",
        "10_01.amc.bak",
        "10_011.amc",
        "11_01.amc",
        "08_01.amc",
    ):
        (tmp_path / name).touch()
    files = find_preset_files("soccer", tmp_path)
    assert files.trials == ["10_01", "10_03"]
    assert files.missing == ["10_02.amc", "10_05.amc", "10_06.amc"]
    assert (
        list(files.skipped) == ["11_01.amc"] and "no skeleton 11.asf" in files.skipped["11_01.amc"]
    )
    walk = find_preset_files("walk", tmp_path)
    assert walk.trials == [] and "08_01.amc" in walk.skipped and "07_01.amc" in walk.missing


def test_build_preset_from_a_subset(source, tmp_path):
    for name in ("07.asf", "07_01.amc"):
        (tmp_path / name).symlink_to(source.root / name)
    (tmp_path / "08_01.amc").touch()  # no 08.asf: skipped unread
    demos = build_preset("walk", tmp_path)
    assert len(demos) == 1 and len(demos.episodes[0]) == source.resampled("07_01")
    assert demos.dt == 0.015
    prov = demos.provenance
    assert prov["trials"] == ["07_01"] and prov["preset"] == "walk"
    assert "07_02.amc" in prov["missing_trials"] and "08_01.amc" in prov["skipped_trials"]
    assert demos.feature_names == feature_names(Humanoid().layout)


def test_build_preset_errors(monkeypatch, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    with pytest.raises(FileNotFoundError, match=ENV_VAR):
        build_preset("walk")
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match=f"{ENV_VAR}=.*nowhere.*does not exist"):
        build_preset("walk")
    with pytest.raises(ValueError, match=r"\['jog', 'soccer', 'walk'\]"):
        build_preset("dance", tmp_path)
    with pytest.raises(FileNotFoundError, match="none of its trials"):
        build_preset("jog", tmp_path)
    with pytest.raises(ValueError, match="08_01.amc is subject 08 but the skeleton is 07.asf"):
        from_files(tmp_path / "07.asf", [tmp_path / "08_01.amc"])


# ----- commands and drawing -------------------------------------------------------------------
def test_demos_mocap_command_provenance(source, tmp_path, capsys):
    root = source.root
    out = tmp_path / "walk.npz"
    code = coil_main(
        [
            "demos",
            "mocap",
            "--asf",
            str(root / "07.asf"),
            "--amc",
            str(root / "07_01.amc"),
            str(root / "07_09.amc"),
            "-o",
            str(out),
        ]
    )
    assert code == 0
    demos = Demonstrations.load(out)
    prov = demos.provenance
    assert (prov["source"], prov["body"], prov["subject"]) == ("cmu-mocap", "cmu-human", "07")
    assert prov["trials"] == ["07_01", "07_09"] and demos.dt == 0.015
    assert prov["files"]["07_01.amc"] == (
        "97cdb8296c5a9a37a2eaca7ce214b9dbaef49016f7e28c22c5b74688fcd8e0e3"  # SOURCE.md
        if source.full
        else "524a7e81a9b963d901a190f91dba7fefed39bde9cc086425e0105709e47e2192"  # README.md
    )
    assert prov["files"]["07.asf"] == hashlib.sha256((root / "07.asf").read_bytes()).hexdigest()
    assert prov["tool_version"] and prov["markers"]["left_leg/foot"] == "end of ltibia"
    assert f"07_09: {source.resampled('07_09')} frames" in capsys.readouterr().out

    png = tmp_path / "walk.png"
    assert coil_main(["demos", "show", str(out), "-o", str(png), "--episode", "1"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    from coil.metrics.wasserstein import demonstrations_baseline

    capsys.readouterr()
    assert coil_main(["demos", "baseline", str(out), "--ground", "sqeuclidean"]) == 0
    text = capsys.readouterr().out
    norm = [n for n in demos.feature_names if "/pos_norm/" in n]
    expected = demonstrations_baseline(
        demos.episodes, "sqeuclidean", feature_names=demos.feature_names, select=norm
    )
    assert f"{expected:.6g}" in text and "pos_norm" in text and "1 pairs" in text


def test_demos_preset_command_without_directory(monkeypatch, capsys, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    assert coil_main(["demos", "preset", "walk", "-o", str(tmp_path / "x.npz")]) == 2
    assert ENV_VAR in capsys.readouterr().err


def test_demos_preset_command_reports(source, tmp_path, capsys):
    for name in ("35.asf", "35_17.amc"):
        (tmp_path / name).symlink_to(source.root / name)
    (tmp_path / "35_01.amc").touch()  # not a jog trial: ignored
    out = tmp_path / "jog.npz"
    assert coil_main(["demos", "preset", "jog", "--dir", str(tmp_path), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "found: 35_17" in text and "35_18.amc" in text
    assert f"35_17: {source.resampled('35_17')} frames" in text
    assert Demonstrations.load(out).provenance["trials"] == ["35_17"]


def _fake(layout, frames: int = 30) -> Demonstrations:
    names = feature_names(layout)
    t = np.arange(frames)[:, None] * 0.05
    data = np.sin(t + np.arange(len(names))[None, :]) * 0.1 + 0.5
    return Demonstrations([data, data[::-1].copy()], names, 0.05, {"source": "test"})


def test_show_draws_cheetah_and_rel_only(tmp_path):
    cheetah = _fake(Cheetah3().layout)
    assert Path(show(cheetah, tmp_path / "c.png")).read_bytes()[:4] == b"\x89PNG"
    rel_only = cheetah.select([n for n in cheetah.feature_names if "/pos_abs/" not in n])
    fig = draw(rel_only, episode=1, every=5)
    assert "relative to each limb's base" in fig.axes[0].get_title()  # pos_rel, in words
    with pytest.raises(ValueError, match="episode 2 out of range"):
        draw(rel_only, episode=2)
