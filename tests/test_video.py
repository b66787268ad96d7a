"""``coil video``: a tiny run renders to MP4 and GIF files of the expected frame count."""

from __future__ import annotations

import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from coil.cli import main
from coil.demos.format import Demonstrations
from coil.results.video import render_video, shared_markers

imageio = pytest.importorskip("imageio", reason="video needs the 'video' extra (imageio)")
pytest.importorskip("imageio_ffmpeg", reason="video needs the 'video' extra (imageio-ffmpeg)")


def _renderer_problem() -> str | None:
    """Why MuJoCo cannot render offscreen here, or None when it can."""
    import mujoco

    try:
        renderer = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 16, 16)
    except Exception as exc:
        return f"no offscreen OpenGL renderer for MuJoCo here: {exc}"
    renderer.close()
    return None


pytestmark = pytest.mark.xdist_group("tiny_runs")


@pytest.fixture
def run(tiny_runs, gait_demos) -> tuple[Path, Path]:
    """The session's tiny sail run (seed 0) and its demonstrations."""
    problem = _renderer_problem()
    if problem:
        pytest.skip(problem)
    return tiny_runs / "sail" / "s0", gait_demos


def test_coil_video_writes_mp4_and_gif_of_the_expected_length(run, tmp_path):
    run_dir, demos = run
    out = tmp_path / "clip"
    assert (
        main(
            [
                "video",
                str(run_dir),
                "-o",
                str(out),
                "--frames",
                "12",
                "--demos",
                str(demos),
                "--size",
                "160",
            ]
        )
        == 0
    )
    reader = imageio.v2.get_reader(out.with_suffix(".mp4"))
    assert reader.count_frames() == 12
    assert reader.get_meta_data()["fps"] == pytest.approx(20.0)  # the cheetah's 0.05 s step
    frames = imageio.v3.imread(out.with_suffix(".gif"), index=None)
    assert frames.shape == (12, 160, 320, 3)
    left, right = frames[:, :, :160], frames[:, :, 160:]
    assert left.std() > 10 and right.std() > 10  # a render and a stick figure, not blank
    assert np.abs(np.diff(left.astype(int), axis=0)).max() > 0  # the imitator moves


def test_checkpointed_run_renders_from_its_checkpoint(run, tmp_path):
    """Before a run finishes there is no policy.pt or final_morphology.json: the checkpoint's
    agent and best morphology so far are used."""
    run_dir, demos = run
    partial = tmp_path / "partial"
    shutil.copytree(run_dir, partial)
    for name in ("policy.pt", "final_morphology.json", "summary.json"):
        (partial / name).unlink()
    result = render_video(partial, tmp_path / "p", frames=3, demos=demos, size=96, formats=["mp4"])
    assert result["frames"] == 3 and [Path(f).suffix for f in result["files"]] == [".mp4"]
    assert imageio.v2.get_reader(result["files"][0]).count_frames() == 3
    assert set(result["morphology"]) == {"bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot"}


def test_matched_markers_are_the_tasks_shared_ones(run):
    _, demos = run
    names = gym.make("coil/Cheetah3-v0").unwrapped.feature_names
    keys = shared_markers(names, Demonstrations.load(demos).feature_names, ("knee", "tip"))
    assert keys == ["back/knee", "back/tip", "front/knee", "front/tip"]  # no 'ankle': 2-seg


def test_size_must_suit_the_encoder(run, tmp_path):
    with pytest.raises(ValueError, match="multiple of 16"):
        render_video(run[0], tmp_path / "x", size=100, demos=run[1])


def test_markers_are_projected_where_the_camera_looks(run):
    """The tracking camera looks at the torso: that point projects to the image centre."""
    import coil.results.video as video

    env = gym.make("coil/Cheetah3-v0")
    env.reset(seed=0)
    camera = video.TrackingCamera(env.unwrapped.model, 64)
    camera.render(env.unwrapped.data)
    centre = camera.project(np.asarray(camera.camera.lookat))[0]
    np.testing.assert_allclose(centre, [31.5, 31.5], atol=0.01)
    behind = camera.project(np.asarray(camera.renderer.scene.camera[0].pos) - [0, 1.0, 0])
    assert np.isnan(behind).all()
    camera.close()


def test_cheetah_demonstrator_is_replayed_from_its_shipped_expert(run, tmp_path):
    """The shipped cheetah2 demonstrations name the expert that recorded them: its body is
    re-simulated beside the imitator, reproducing the recorded markers."""
    from coil.results.video import ExpertReplay
    from coil.tasks import SHIPPED_DEMOS

    shipped = Demonstrations.load(SHIPPED_DEMOS / "cheetah2_expert.npz")
    if ExpertReplay.policy_for(shipped) is None:
        pytest.skip("the shipped cheetah2 expert policy is not in coil/data/experts")
    result = render_video(run[0], tmp_path / "b", frames=6, demos=shipped, size=96, formats=["gif"])
    assert result["demonstrator"] == "body" and result["gif_frames"] == 6
    assert result["replay_max_error"] < 1e-3  # metres: the replay is the recording
    frames = imageio.v3.imread(tmp_path / "b.gif", index=None)
    assert frames.shape == (6, 96, 192, 3) and frames[:, :, 96:].std() > 10
    with pytest.raises(ValueError, match="not recorded by a shipped expert"):
        render_video(run[0], tmp_path / "x", frames=1, demos=run[1], demonstrator="body")


COMMITTED_HUMANOID = Path(__file__).resolve().parents[1] / "docs" / "results" / "humanoid-jog"


def test_a_committed_humanoid_run_renders_from_a_copy_outside_the_repository(tmp_path, capsys):
    """A fresh clone elsewhere: the committed run's manifest names its demonstrations relative
    to the package (``package:demos/cmu_jog.npz``), not a path of the machine that made it, so
    ``coil video`` needs no ``--demos``."""
    problem = _renderer_problem()
    if problem:
        pytest.skip(problem)
    clone = tmp_path / "elsewhere" / "coil-s0"
    shutil.copytree(COMMITTED_HUMANOID / "coil-s0", clone)
    assert not clone.resolve().is_relative_to(COMMITTED_HUMANOID.parents[2])
    out = tmp_path / "jog"
    argv = ["video", str(clone), "-o", str(out), "--frames", "6", "--size", "96"]
    assert main([*argv, "--formats", "mp4"]) == 0
    assert "note" not in capsys.readouterr().err  # the recorded file itself, no fallback
    frames = np.stack(list(imageio.v3.imiter(out.with_suffix(".mp4"))))
    assert frames.shape == (6, 96, 192, 3)
    left, right = frames[:, :, :96].astype(int), frames[:, :, 96:].astype(int)
    assert left.std() > 10 and right.std() > 10  # the humanoid and the mocap figure, not blank
    assert np.abs(np.diff(left, axis=0)).max() > 0  # the imitator moves
    assert np.abs(np.diff(right, axis=0)).max() > 0  # the demonstrator moves
