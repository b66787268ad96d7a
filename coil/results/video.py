"""Videos of a run: the imitator at its best morphology beside the demonstrator.

Left panel: the imitator, rendered by MuJoCo offscreen (headless: importing coil selects EGL),
acting deterministically with the run's policy at the run's best morphology, its matched markers
projected onto the image as coloured dots (they sit inside the limbs, so they are drawn over the
render rather than in 3D). Right panel: the demonstrator. For the cheetah tasks its body: the
shipped demonstrations were recorded from a shipped SAC expert, deterministically from known reset
seeds, so the expert is re-simulated in the demonstrator's environment (the recorded markers are
drawn on it; the largest difference between replay and recording is reported). For the mocap
tasks (or any file without a replayable expert) a stick figure drawn from the file's markers
(chains from :func:`coil.demos.plot.chains`). A marker both bodies share — the ones the task
compares, e.g. ``back/knee`` and ``back/tip`` — has the same colour in both panels; the
stick figure's other markers are grey.

Both panels show the same simulated time (demonstration frames are picked by time, so different
control steps line up) at the same scale (the stick panel spans what the camera sees at the
body's distance). Frames stream to MP4 (H.264) and GIF through imageio-ffmpeg, so memory does not
grow with the video's length. (Matplotlib's ``FFMpegWriter`` would do the same but redraws the
whole figure once per output file and frame — ``grab_frame`` is a ``savefig`` — while here each
frame is blitted once and its pixels go to both streams.)

The run is read through :class:`~coil.runs.rundir.RunDir`: its config, its policy
(``policy.pt``, or the checkpoint's agent while it runs) and its best body
(:meth:`RunDir.best_morphology`); no training loop is built.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import textwrap
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from coil.config import RunConfig
from coil.demos.format import Demonstrations
from coil.demos.plot import chains, limb_groups, limb_markers, marker_vector
from coil.envs import make
from coil.envs.base import DEFAULT_CAMERA
from coil.envs.rollout import EVAL_SEED, UnitActions, rollout
from coil.markers import AXES
from coil.rl.sac import SAC
from coil.robots.morphology import MorphologySpace
from coil.runs.rundir import RunDir
from coil.tasks import Task, get_task

EXPERTS = Path(__file__).resolve().parents[1] / "data" / "experts"  # shipped SAC experts
GIF_MAX_FPS = 25.0  # GIF delays are in 1/100 s and browsers slow down delays under 2/100 s
DEMONSTRATORS = ("auto", "body", "markers")
# imageio-ffmpeg's settings per output format; a GIF gets a palette per frame and loops.
ENCODERS = {
    "mp4": {"codec": "libx264", "pix_fmt_out": "yuv420p", "quality": 7, "macro_block_size": 16},
    "gif": {"codec": "gif", "pix_fmt_out": "pal8", "quality": None, "macro_block_size": 1,
            "output_params": ["-filter_complex", "split[a][b];[a]palettegen=stats_mode=single[p];"
                              "[b][p]paletteuse=new=1", "-loop", "0"]},
}  # fmt: skip


class RendererUnavailable(RuntimeError):
    """MuJoCo could not open an offscreen OpenGL context (no EGL/OSMesa here)."""


@dataclass
class Imitator:
    """A finished (or checkpointed) run's policy and best body."""

    config: RunConfig
    agent: SAC
    xi: np.ndarray
    names: tuple[str, ...]


def load_imitator(run: RunDir, space: MorphologySpace, config: RunConfig | None = None) -> Imitator:
    """The run's policy (``policy.pt``, else the checkpoint's agent) and best morphology."""
    config = config if config is not None else run.config()
    return Imitator(config, run.agent("cpu"), run.best_morphology(space), tuple(space.names))


def shared_markers(
    imitator_names: Sequence[str], demo_names: Sequence[str], markers: Sequence[str] | None = None
) -> list[str]:
    """``limb/marker`` keys present in both feature tables (only ``markers`` if given): the
    correspondences the task's distance compares."""
    mine = {f"{limb}/{m}" for limb, ms in limb_markers(imitator_names).items() for m in ms}
    keys = [f"{limb}/{m}" for limb, ms in limb_markers(demo_names).items() for m in ms]
    return [k for k in keys if k in mine and (markers is None or k.split("/")[1] in markers)]


def marker_colours(keys: Sequence[str]) -> dict[str, tuple[float, float, float, float]]:
    """One distinct colour per matched marker (tab10, tab20 past ten)."""
    cmap = colormaps["tab10" if len(keys) <= 10 else "tab20"]
    return {k: tuple(float(c) for c in cmap(i % cmap.N)) for i, k in enumerate(keys)}


class StickPanel:
    """Draws demonstration frames as a stick figure into an axes (captioned with the
    demonstrator), reusing its artists.

    Coordinates are taken relative to the figure's torso (x) so the axes limits never change:
    the figure can be blitted over a static background. Ticks on the ground line move with the
    demonstrator, showing its forward motion as the imitator's tracking camera does.
    """

    TICK = 0.5  # m between ground ticks

    def __init__(
        self, ax, demos: Demonstrations, colours: dict[str, tuple], width_m: float
    ) -> None:
        self.ax, self.demos, self.colours, self.width = ax, demos, colours, width_m
        self.limbs = limb_markers(demos.feature_names)
        self._cache: dict[int, tuple[dict[str, np.ndarray], str, np.ndarray | None, float]] = {}
        line = ax.plot
        self.ground = line([], [], color="0.55", lw=1.0)[0]
        self.ticks = line([], [], color="0.55", lw=1.0)[0]
        self.torso = line([], [], color="0.3", lw=3, solid_capstyle="round")[0]
        self.bones = {limb: line([], [], color="0.45", lw=2)[0] for limb in self.limbs}
        self.dots = {}
        for limb, markers in self.limbs.items():
            for m in markers:
                key = f"{limb}/{m}"
                matched = key in colours
                self.dots[key] = line(
                    [],
                    [],
                    "o",
                    color=colours.get(key, "0.6"),
                    ms=7 if matched else 4,
                    mec="k" if matched else "none",
                    mew=0.6,
                    label=key if matched else None,
                    zorder=3,
                )[0]
        self.neck = line([], [], color="0.3", lw=1.5)[0]
        self.head = line([], [], "o", color="0.3", ms=11, mfc="white")[0]
        half = 0.5 * width_m
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.text(
            0.5,
            0.98,
            f"demonstrator: {_demonstrator_name(demos)}\n(its markers from the demonstration file)",
            transform=ax.transAxes,
            ha="center",
            va="top",
            fontsize=6,
        )

    @property
    def artists(self) -> list:
        return [
            self.ground,
            self.ticks,
            self.torso,
            *self.bones.values(),
            *self.dots.values(),
            self.neck,
            self.head,
        ]

    def _episode(self, episode: int) -> tuple[dict[str, np.ndarray], str, np.ndarray | None, float]:
        if episode not in self._cache:
            limb_chains, flavour = chains(self.demos, episode)
            head = marker_vector(self.demos, episode, "torso/head/pos_rel")
            bases_z = np.mean([c[:, 0, 2] for c in limb_chains.values()], axis=0)
            self._cache[episode] = (limb_chains, flavour, head, float(np.median(bases_z)))
        return self._cache[episode]

    def show(self, episode: int, t: int) -> None:
        """Put frame ``t`` of demonstration ``episode`` into the artists (not yet drawn)."""
        limb_chains, flavour, head, z_mid = self._episode(episode)
        bases = np.stack([c[t, 0] for c in limb_chains.values()])
        origin = np.array([bases[:, 0].mean(), 0.0, z_mid])
        centroids = [
            np.mean([limb_chains[m][t, 0] for m in members], axis=0) - origin
            for members in limb_groups(list(limb_chains)).values()
        ]
        torso = np.stack(centroids) if len(centroids) > 1 else bases - origin
        self.torso.set_data(torso[:, 0], torso[:, 2])
        for limb, chain in limb_chains.items():
            pts = chain[t] - origin
            self.bones[limb].set_data(pts[:, 0], pts[:, 2])
            for k, m in enumerate(self.limbs[limb], start=1):
                self.dots[f"{limb}/{m}"].set_data([pts[k, 0]], [pts[k, 2]])
        if head is not None:
            top = centroids[-1] + head[t]
            self.neck.set_data([centroids[-1][0], top[0]], [centroids[-1][2], top[2]])
            self.head.set_data([top[0]], [top[2]])
        half = 0.5 * self.width
        on_ground = flavour == "pos_abs"  # world heights: the ground is z = 0
        self.ground.set_data([-half, half], [-z_mid, -z_mid] if on_ground else [np.nan] * 2)
        k = np.arange(
            math.ceil((origin[0] - half) / self.TICK),
            math.floor((origin[0] + half) / self.TICK) + 1,
        )
        xs = k * self.TICK - origin[0]  # world ticks at multiples of TICK, torso-relative
        tick_x = np.repeat(xs, 3)
        tick_z = np.tile([-z_mid, -z_mid - 0.06, np.nan], len(xs))
        self.ticks.set_data(tick_x, tick_z if on_ground else np.full_like(tick_z, np.nan))


class TrackingCamera:
    """Offscreen MuJoCo renderer with the env's tracking camera; projects markers to pixels."""

    def __init__(self, model: mujoco.MjModel, size: int, shadows: bool = False) -> None:
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, size)
        model.vis.global_.offheight = max(model.vis.global_.offheight, size)
        try:
            self.renderer = mujoco.Renderer(model, height=size, width=size)
        except Exception as exc:  # no OpenGL context can be made on this machine
            raise RendererUnavailable(
                f"MuJoCo cannot render offscreen here (MUJOCO_GL={os.environ.get('MUJOCO_GL')}):"
                f" {exc}. Install EGL (Debian: libegl1 libgl1) or OSMesa and set MUJOCO_GL"
            ) from exc
        # Software OpenGL (EGL on llvmpipe) spends most of a frame on shadows: off by default.
        self.shadows = shadows
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(shadows)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        self.camera.trackbodyid = 1
        for key, value in DEFAULT_CAMERA.items():
            setattr(self.camera, key, value)
        # What the camera spans at the tracked body's distance: the stick panel's width.
        self.width_m = (
            2.0 * DEFAULT_CAMERA["distance"] * math.tan(math.radians(model.vis.global_.fovy) / 2.0)
        )

    def render(self, data: mujoco.MjData) -> np.ndarray:
        self.renderer.update_scene(data, camera=self.camera)
        return self.renderer.render()

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(N, 2)`` (column, row; pixel centres at integers, as ``imshow``
        draws them) of world points ``(N, 3)`` in the last rendered view; NaN behind the
        camera. Markers sit inside the limbs, so they are drawn over the image, not in 3D."""
        # The scene holds a stereo pair (eyes ± ipd/2 apart); a mono image uses their average.
        cam = mujoco.mjv_averageCamera(*self.renderer.scene.camera)
        forward, up = np.asarray(cam.forward), np.asarray(cam.up)
        right = np.cross(forward, up)
        rel = np.atleast_2d(points) - np.asarray(cam.pos)
        depth = rel @ forward
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (rel @ right) * cam.frustum_near / depth
            y = (rel @ up) * cam.frustum_near / depth
        top, bottom = cam.frustum_top, cam.frustum_bottom
        size = self.renderer.height
        half_w = 0.5 * (top - bottom) * self.renderer.width / size
        col = (x - (cam.frustum_center - half_w)) / (2 * half_w) * self.renderer.width - 0.5
        row = (top - y) / (top - bottom) * size - 0.5
        out = np.stack([col, row], axis=1)
        out[depth <= 0] = np.nan
        return out

    def close(self) -> None:
        self.renderer.close()


def imitator_frames(
    env: gym.Env, imitator: Imitator, episodes: int, max_frames: int | None, seed: int
) -> Iterator[tuple[int, int, np.ndarray]]:
    """Deterministic episodes at the imitator's body: ``(episode, step, features)`` per frame,
    the reset state included; stops after ``max_frames`` frames."""

    def policy(obs: np.ndarray) -> np.ndarray:
        return imitator.agent.act(obs, imitator.xi, deterministic=True)

    steps = rollout(UnitActions(env), policy, episodes, seed, morphology=imitator.xi)
    frames = (s for s in steps if not s.diverged)
    for step in frames if max_frames is None else itertools.islice(frames, max_frames):
        yield step.episode, step.t, step.info["features"]


class _Writers:
    """MP4 and GIF streams (imageio-ffmpeg, :data:`ENCODERS`); every frame goes to the MP4, every
    ``gif_every``-th to the GIF (its rate capped at :data:`GIF_MAX_FPS`)."""

    def __init__(
        self, out: Path, size: tuple[int, int], fps: float, formats: Sequence[str]
    ) -> None:
        import imageio_ffmpeg  # the optional [video] extra: imported when a video is written

        unknown = [f for f in formats if f not in ENCODERS]
        if unknown:
            raise ValueError(f"unknown video format {unknown[0]!r}; expected mp4 or gif")
        self.gif_every = max(1, math.ceil(fps / GIF_MAX_FPS))
        self.paths = [out.with_suffix(f".{fmt}") for fmt in formats]
        self.streams = []
        self.count = 0
        for fmt, path in zip(formats, self.paths, strict=True):
            every = self.gif_every if fmt == "gif" else 1
            stream = imageio_ffmpeg.write_frames(
                str(path), size, fps=fps / every, ffmpeg_log_level="error", **ENCODERS[fmt]
            )
            stream.send(None)
            self.streams.append((stream, every))

    def write(self, frame: np.ndarray) -> None:
        for stream, every in self.streams:
            if self.count % every == 0:
                stream.send(np.ascontiguousarray(frame))
        self.count += 1

    def close(self) -> None:
        for stream, _ in self.streams:
            stream.close()


class RenderPanel:
    """A MuJoCo render in an axes with the matched markers projected on it as coloured dots."""

    def __init__(
        self, ax, camera: TrackingCamera, keys: Sequence[str], colours: dict[str, tuple], label: str
    ) -> None:
        size = camera.renderer.height
        self.camera, self.keys = camera, list(keys)
        ax.set_axis_off()
        self.image = ax.imshow(np.zeros((size, size, 3), np.uint8), interpolation="nearest")
        self.marks = {
            k: ax.plot([], [], "o", color=colours[k], ms=6, mec="k", mew=0.6)[0] for k in keys
        }
        ax.set_xlim(-0.5, size - 0.5)
        ax.set_ylim(size - 0.5, -0.5)
        self.caption = ax.text(
            0.02,
            0.98,
            label,
            transform=ax.transAxes,
            va="top",
            fontsize=6,
            color="white",
            bbox={"facecolor": "black", "alpha": 0.45, "lw": 0},
        )

    @property
    def artists(self) -> list:
        return [self.image, *self.marks.values(), self.caption]

    def show(self, data: mujoco.MjData, markers: np.ndarray | None) -> None:
        """Render ``data``; ``markers`` ``(len(keys), 3)`` are world positions of the keys."""
        self.image.set_data(self.camera.render(data))
        if markers is not None and self.keys:
            for key, (col, row) in zip(self.keys, self.camera.project(markers), strict=True):
                self.marks[key].set_data([col], [row])


class ExpertReplay:
    """The demonstrator's body, re-simulated: the shipped SAC expert that recorded ``demos``,
    rolled out again deterministically from the recording's reset seeds.

    On the same CPU build this reproduces the recorded markers; ``max_error`` tracks the largest
    difference seen, so a replay that drifted (another platform's floating point) is reported.
    """

    def __init__(self, demos: Demonstrations, policy: Path) -> None:
        prov = demos.provenance
        self.demos = demos
        body = prov.get("body_file")
        self.env = make(prov.get("mjcf_file") or body, body=body) if body else make(prov["env_id"])
        self.base = self.env.unwrapped
        if tuple(self.base.feature_names) != tuple(demos.feature_names):
            raise ValueError("the demonstrations' columns are not this body's feature table")
        self.base.set_morphology(prov["morphology"])
        self.agent = SAC.load(policy, device="cpu")
        self.seed = int(prov.get("seed", 0))
        self.episode, self.t, self.done = -1, 0, False
        self.max_error = 0.0

    @staticmethod
    def policy_for(demos: Demonstrations) -> Path | None:
        """The shipped expert that recorded ``demos``, or None (mocap, other policies)."""
        prov = demos.provenance
        if prov.get("source") != "sac-expert" or not prov.get("policy_file"):
            return None
        path = EXPERTS / str(prov["policy_file"])
        return path if path.exists() and prov.get("env_id") and prov.get("morphology") else None

    def seek(self, episode: int, t: int) -> None:
        """Advance the simulation to frame ``t`` of ``episode`` (resetting when going back)."""
        if episode != self.episode or t < self.t:
            self._steps = rollout(self.env, self._act, 1, self.seed + episode)
            self.episode, self.t, self.done = episode, 0, next(self._steps).done
        while self.t < t and not self.done:
            self.done = next(self._steps).done
            self.t += 1
        recorded = self.demos.episodes[episode]
        if self.t < len(recorded):
            now = self.base.markers.read(self.base.data)
            self.max_error = max(self.max_error, float(np.abs(now - recorded[self.t]).max()))

    def _act(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs, deterministic=True)

    def close(self) -> None:
        self.env.close()


@dataclass(frozen=True)
class Matched:
    """The markers both bodies share (:func:`shared_markers`), a colour each, and their
    position columns in the imitator's and the demonstrations' feature tables."""

    keys: list[str]
    colours: dict[str, tuple[float, float, float, float]]
    imitator_columns: dict[str, list[int]]
    demo_columns: dict[str, list[int]]

    @classmethod
    def between(
        cls, imitator_names: Sequence[str], demos: Demonstrations, markers: Sequence[str] | None
    ) -> Matched:
        keys = shared_markers(imitator_names, demos.feature_names, markers)

        def columns(names: Sequence[str]) -> dict[str, list[int]]:
            index = {n: i for i, n in enumerate(names)}
            return {k: [index[f"{k}/pos_abs/{a}"] for a in AXES] for k in keys}

        return cls(
            keys, marker_colours(keys), columns(imitator_names), columns(demos.feature_names)
        )

    def on_imitator(self, features: np.ndarray) -> np.ndarray | None:
        """World positions ``(len(keys), 3)`` of the matched markers in imitator features."""
        return _positions(features, self.keys, self.imitator_columns)

    def on_demonstrator(self, frame: np.ndarray) -> np.ndarray | None:
        """The same in one recorded demonstration frame."""
        return _positions(frame, self.keys, self.demo_columns)


def _positions(row: np.ndarray, keys: list[str], columns: dict[str, list[int]]):
    return np.stack([row[columns[k]] for k in keys]) if keys else None


class ReplayPanel:
    """The demonstrator's re-simulated body (:class:`ExpertReplay`) with the recorded markers."""

    def __init__(self, ax, replay: ExpertReplay, camera: TrackingCamera, matched: Matched) -> None:
        self.replay, self.matched = replay, matched
        who = _demonstrator_name(replay.demos)
        self.panel = RenderPanel(
            ax,
            camera,
            matched.keys,
            matched.colours,
            f"demonstrator {who}: its expert policy replayed\n(dots: the recorded markers)",
        )

    @property
    def artists(self) -> list:
        return self.panel.artists

    def show(self, episode: int, t: int) -> None:
        self.replay.seek(episode, t)
        recorded = self.replay.demos.episodes[episode][t]
        self.panel.show(self.replay.base.data, self.matched.on_demonstrator(recorded))


def _demonstrator_name(demos: Demonstrations) -> str:
    return demos.provenance.get("body") or demos.provenance.get("source", "demonstrator")


class SideBySide:
    """The video's figure: the imitator (left) beside the demonstrator (``right``, built on the
    right axes), a clock, and a legend of the matched markers. Each frame redraws only its
    moving artists (blitting) over the static background drawn once."""

    def __init__(
        self,
        size: int,
        camera: TrackingCamera,
        caption: str,
        matched: Matched,
        right: Callable[[Axes], ReplayPanel | StickPanel],
    ) -> None:
        self.fig = Figure(figsize=(2 * size / 100, size / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        left_ax = self.fig.add_axes((0.0, 0.0, 0.5, 1.0))
        self.left = RenderPanel(left_ax, camera, matched.keys, matched.colours, caption)
        self.clock = left_ax.text(
            0.02, 0.02, "", transform=left_ax.transAxes, fontsize=7, color="white"
        )
        self.right = right(right_ax := self.fig.add_axes((0.5, 0.0, 0.5, 1.0)))
        legend = self._legend(right_ax, matched.keys)
        # Drawn in this order over the static background, the legend last (on top).
        self.animated = [*self.left.artists, self.clock, *self.right.artists, *legend]
        for artist in self.animated:
            artist.set_animated(True)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _legend(self, ax: Axes, keys: list[str]) -> list:
        if not keys:
            return []
        return [
            ax.legend(
                handles=[self.left.marks[k] for k in keys],
                labels=keys,
                loc="lower center",
                fontsize=5,
                ncols=min(4, len(keys)),
                title="same colour = matched marker",
                title_fontsize=5,
                framealpha=0.6,
            )
        ]

    def frame(self) -> np.ndarray:
        """The figure's pixels ``(size, 2 size, 3)`` with the artists as they are now."""
        self.canvas.restore_region(self.background)
        for artist in self.animated:
            self.fig.draw_artist(artist)
        return np.asarray(self.canvas.buffer_rgba())[..., :3]


def render_video(
    run_dir: str | os.PathLike,
    out: str | os.PathLike | None = None,
    episodes: int = 1,
    frames: int | None = None,
    demos: Demonstrations | str | os.PathLike | None = None,
    size: int = 320,
    formats: Sequence[str] = ("mp4", "gif"),
    seed: int = EVAL_SEED,
    demo_episode: int | None = None,
    shadows: bool = False,
    demonstrator: str = "auto",
) -> dict:
    """Render ``episodes`` deterministic episodes of the run (at most ``frames`` frames) beside
    the demonstrator; writes ``OUT.mp4`` and ``OUT.gif`` (default ``RUN_DIR/video``).

    Args:
        demos: the demonstrations the run imitated, when not the task's own (a run does not
            record which file it was given).
        size: height of a panel in pixels (a multiple of 16; the frame is ``2 size × size``).
        demo_episode: the demonstration episode to show (default: imitator episode k beside
            demonstration episode k, cycling; a demonstration shorter than the rollout loops).
        shadows: MuJoCo shadows (about 4× slower with software OpenGL).
        demonstrator: ``body`` (re-simulate the shipped expert that recorded the
            demonstrations: the cheetah tasks), ``markers`` (a stick figure from the file's
            markers: mocap, or any file) or ``auto`` (body where possible).

    Returns ``{"files", "frames", "gif_frames", "fps", "morphology", "demonstrator",
    "replay_max_error"}``.
    """
    _check_options(size, episodes, frames, demonstrator)
    run = RunDir(run_dir)
    config = run.config()
    task = get_task(config.task)
    demos = _demonstrations(task, demos)
    expert = _expert_policy(demos, demonstrator)
    env = _imitator_env(task, config)
    base = env.unwrapped
    imitator = load_imitator(run, base.robot.space, config)
    matched = Matched.between(base.feature_names, demos, task.markers)
    out = _out_prefix(run, out)
    base.set_morphology(imitator.xi)
    env.reset(seed=seed)
    with contextlib.ExitStack() as stack:
        stack.callback(env.close)
        camera = stack.enter_context(contextlib.closing(TrackingCamera(base.model, size, shadows)))
        replay = ExpertReplay(demos, expert) if expert is not None else None
        right = _demonstrator_panel(stack, replay, demos, matched, camera)
        caption = _imitator_caption(base.robot, imitator)
        scene = SideBySide(size, camera, caption, matched, right)
        writers = _Writers(out, (2 * size, size), 1.0 / base.dt, formats)
        stack.enter_context(contextlib.closing(writers))
        for ep, step, features in imitator_frames(env, imitator, episodes, frames, seed):
            scene.left.show(base.data, matched.on_imitator(features))
            scene.right.show(*demo_frame(demos, ep, step * base.dt, demo_episode))
            scene.clock.set_text(f"episode {ep + 1}  t = {step * base.dt:.2f} s")
            writers.write(scene.frame())
    return _report(writers, 1.0 / base.dt, imitator, replay)


def _report(writers: _Writers, fps: float, imitator: Imitator, replay: ExpertReplay | None) -> dict:
    """What :func:`render_video` returns."""
    gif = any(p.suffix == ".gif" for p in writers.paths)
    return {
        "files": [str(p) for p in writers.paths],
        "frames": writers.count,
        "gif_frames": math.ceil(writers.count / writers.gif_every) if gif else 0,
        "fps": fps,
        "morphology": dict(zip(imitator.names, map(float, imitator.xi), strict=True)),
        "demonstrator": "body" if replay is not None else "markers",
        "replay_max_error": replay.max_error if replay is not None else None,
    }


def _demonstrator_panel(
    stack: contextlib.ExitStack,
    replay: ExpertReplay | None,
    demos: Demonstrations,
    matched: Matched,
    camera: TrackingCamera,
) -> Callable[[Axes], ReplayPanel | StickPanel]:
    """What the right panel shows: the replayed expert (its own camera, closed with ``stack``)
    or a stick figure as wide as the imitator's camera sees."""
    if replay is None:
        return lambda ax: StickPanel(ax, demos, matched.colours, camera.width_m)
    stack.enter_context(contextlib.closing(replay))
    replay.seek(0, 0)
    size, shadows = camera.renderer.height, camera.shadows
    replay_camera = stack.enter_context(
        contextlib.closing(TrackingCamera(replay.base.model, size, shadows))
    )
    return lambda ax: ReplayPanel(ax, replay, replay_camera, matched)


def _check_options(size: int, episodes: int, frames: int | None, demonstrator: str) -> None:
    if size % 16:
        raise ValueError(f"size is {size}; it must be a multiple of 16 (video encoders need it)")
    if episodes < 1 or (frames is not None and frames < 1):
        raise ValueError("episodes and frames must be at least 1")
    if demonstrator not in DEMONSTRATORS:
        raise ValueError(
            f"demonstrator is {demonstrator!r}; expected {', '.join(DEMONSTRATORS[:-1])} or "
            f"{DEMONSTRATORS[-1]}"
        )


def _out_prefix(run: RunDir, out: str | os.PathLike | None) -> Path:
    """``out`` without a video suffix (default ``RUN_DIR/video``); its folder is made."""
    out = Path(out) if out is not None else run / "video"
    out.parent.mkdir(parents=True, exist_ok=True)
    return out.with_suffix("") if out.suffix in (".mp4", ".gif") else out


def _demonstrations(task: Task, demos: Demonstrations | str | os.PathLike | None):
    if isinstance(demos, str | os.PathLike):
        return Demonstrations.load(demos)
    return demos if demos is not None else task.demos()


def _expert_policy(demos: Demonstrations, demonstrator: str) -> Path | None:
    """The shipped expert to replay (``body``, or ``auto`` where there is one), else None."""
    policy = ExpertReplay.policy_for(demos) if demonstrator != "markers" else None
    if demonstrator == "body" and policy is None:
        raise ValueError(
            "the demonstrations were not recorded by a shipped expert policy "
            f"(provenance: {demos.provenance.get('source')!r}); use markers"
        )
    return policy


def _imitator_env(task: Task, config: RunConfig) -> gym.Env:
    """The task's environment with the run's episode limit."""
    limit = config.schedule.max_episode_steps
    return task.make_env(**({"max_episode_steps": limit} if limit else {}))


def _imitator_caption(robot, imitator: Imitator, width: int = 48) -> str:
    config = imitator.config
    body = textwrap.fill(
        robot.space.describe(imitator.xi), width, break_long_words=False, break_on_hyphens=False
    )
    return f"imitator {robot.name} ({config.method}, seed {config.seed}), best morphology\n{body}"


def demo_frame(
    demos: Demonstrations, episode: int, time_s: float, demo_episode: int | None = None
) -> tuple[int, int]:
    """The demonstration ``(episode, frame)`` shown beside imitator ``episode`` at ``time_s``:
    the same simulated time (a shorter demonstration loops); episode ``demo_episode`` if given,
    else the imitator's (cycling through the file's)."""
    d_ep = (episode if demo_episode is None else demo_episode) % len(demos.episodes)
    return d_ep, int(round(time_s / demos.dt)) % len(demos.episodes[d_ep])
