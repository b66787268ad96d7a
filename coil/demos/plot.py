"""A look at a demonstration: a stick-figure strip and the marker heights over time.

Works from the feature table alone, so it draws CMU humanoid demonstrations and cheetah
rollouts alike. Positions are ``pos_abs`` when the file has them (they already move with the
torso), else ``pos_rel`` offset by the integrated ``torso/root/vel_abs``. A limb's base is
``pos_abs - pos_rel`` of its first marker when both exist. Limbs are grouped by the last word of
their name (``left_leg`` → ``leg``, ``back`` → ``back``); the torso is drawn through the groups'
base centroids. The head (``torso/head/pos_rel``) is drawn relative to the last group's base
centroid (the shoulders for the humanoid), an approximation: the torso root itself is not a
feature.

Drawing uses Matplotlib's Agg canvas directly, so no display and no global backend switch.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from coil.demos.format import Demonstrations
from coil.markers import AXES


def limb_markers(names: Sequence[str]) -> dict[str, list[str]]:
    """Limb → its non-base markers, in table order (torso extras left out)."""
    limbs: dict[str, list[str]] = {}
    for name in names:
        parts = name.split("/")
        if len(parts) == 4 and parts[0] != "torso":
            markers = limbs.setdefault(parts[0], [])
            if parts[1] not in markers:
                markers.append(parts[1])
    return limbs


def marker_vector(demos: Demonstrations, episode: int, key: str) -> np.ndarray | None:
    """Columns ``key/x``, ``key/y``, ``key/z`` of one episode, or ``None`` if any is absent."""
    index = {name: k for k, name in enumerate(demos.feature_names)}
    cols = [index.get(f"{key}/{a}") for a in AXES]
    if None in cols:
        return None
    return demos.episodes[episode][:, cols]


def _torso_offset(demos: Demonstrations, episode: int) -> np.ndarray:
    """The torso's displacement from frame 0 (trapezoid over ``torso/root/vel_abs``)."""
    vel = marker_vector(demos, episode, "torso/root/vel_abs")
    frames = len(demos.episodes[episode])
    if vel is None:
        return np.zeros((frames, 3))
    steps = 0.5 * (vel[1:] + vel[:-1]) * demos.dt
    return np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])


def chains(demos: Demonstrations, episode: int = 0) -> tuple[dict[str, np.ndarray], str]:
    """Per limb, the ``(T, 1 + markers, 3)`` chain from its base, and the flavour used."""
    limbs = limb_markers(demos.feature_names)
    if not limbs:
        raise ValueError("no limb marker features (limb/marker/quantity/axis) to draw")
    first = [f"{limb}/{markers[0]}" for limb, markers in limbs.items()]
    flavour = (
        "pos_abs"
        if all(marker_vector(demos, episode, f"{k}/pos_abs") is not None for k in first)
        else "pos_rel"
    )
    offset = _torso_offset(demos, episode)
    out = {}
    for limb, markers in limbs.items():
        points = [marker_vector(demos, episode, f"{limb}/{m}/{flavour}") for m in markers]
        if any(p is None for p in points):
            raise ValueError(f"limb {limb!r} lacks {flavour} features for some of {markers}")
        rel = marker_vector(demos, episode, f"{limb}/{markers[0]}/pos_rel")
        if flavour == "pos_rel":
            points = [p + offset for p in points]
            base = offset
        else:
            base = points[0] - rel if rel is not None else points[0]
        out[limb] = np.stack([base, *points], axis=1)
    return out, flavour


def limb_groups(limbs: Sequence[str]) -> dict[str, list[str]]:
    """Limbs grouped by the last word of their name (``left_leg`` → ``leg``), in order: the
    torso is drawn through each group's base centroid."""
    groups: dict[str, list[str]] = {}
    for limb in limbs:
        groups.setdefault(limb.rsplit("_", 1)[-1], []).append(limb)
    return groups


def draw(
    demos: Demonstrations,
    episode: int = 0,
    every: int | None = None,
    spacing: float | None = None,
    title: str | None = None,
) -> Figure:
    """The figure: top, side view (x–z) of every ``every``-th frame; bottom, marker heights.

    Args:
        every: frame stride of the strip (default: about 12 figures).
        spacing: extra x offset between drawn figures in metres, added to the torso motion so
            that slow or on-the-spot motions stay readable (default: chosen from the data).
    """
    if not 0 <= episode < len(demos.episodes):
        raise ValueError(f"episode {episode} out of range: the file has {len(demos.episodes)}")
    limb_chains, flavour = chains(demos, episode)
    frames = len(demos.episodes[episode])
    every = every or max(1, frames // 12)
    shown = np.arange(0, frames, every)
    colours = {limb: f"C{k % 10}" for k, limb in enumerate(limb_chains)}
    groups = limb_groups(list(limb_chains))
    head = marker_vector(demos, episode, "torso/head/pos_rel")
    if spacing is None:
        spacing = _default_spacing(limb_chains, shown)

    fig = Figure(figsize=(12, 7), layout="constrained")
    FigureCanvasAgg(fig)
    strip, heights = fig.subplots(2, 1, height_ratios=(3, 2))
    for i, t in enumerate(shown):
        shift = np.array([i * spacing, 0.0, 0.0])
        label = f"{t * demos.dt:.2f}s"
        _draw_frame(strip, limb_chains, groups, colours, head, t, shift, label, legend=i == 0)
    strip.set_aspect("equal", adjustable="datalim")
    strip.set_xlabel(f"x (m, forward; figures also offset by {spacing:.2f} m each)")
    above = "" if flavour == "pos_abs" else " above the limb's base"
    strip.set_ylabel(f"height z{above} (m)")
    strip.legend(loc="upper right", fontsize=8, ncols=len(limb_chains))
    strip.set_title(title or _title(demos, episode, flavour, every))
    _draw_heights(heights, np.arange(frames) * demos.dt, demos, limb_chains, colours)
    heights.set_xlabel("time (s)")
    heights.set_ylabel(f"marker height z{above} (m)")
    heights.legend(fontsize=7, ncols=4, loc="upper right")
    heights.grid(alpha=0.3)
    return fig


def _default_spacing(limb_chains: dict[str, np.ndarray], shown: np.ndarray) -> float:
    """Extra x offset that keeps neighbouring figures of the strip apart: about one figure's
    width, less what the torso itself advances between them."""
    all_x = np.concatenate([c[..., 0] for c in limb_chains.values()], axis=1)
    width = float(np.median(all_x.max(axis=1) - all_x.min(axis=1)))
    centre = all_x.mean(axis=1)
    advance = float(np.median(np.abs(np.diff(centre[shown])))) if len(shown) > 1 else 0.0
    return max(0.0, 1.1 * width - advance)


def _draw_frame(
    strip: Axes,
    limb_chains: dict[str, np.ndarray],
    groups: dict[str, list[str]],
    colours: dict[str, str],
    head: np.ndarray | None,
    t: int,
    shift: np.ndarray,
    label: str,
    legend: bool,
) -> None:
    """One stick figure (frame ``t``, moved by ``shift``) with ``label`` above it; with
    ``legend`` its limbs are named in the legend."""
    centroids = []
    for members in groups.values():
        bases = np.stack([limb_chains[m][t, 0] for m in members]) + shift
        centroids.append(bases.mean(axis=0))
    if len(centroids) > 1:
        torso = np.stack(centroids)
    else:
        torso = np.stack([limb_chains[m][t, 0] for m in limb_chains]) + shift
    strip.plot(torso[:, 0], torso[:, 2], color="0.3", lw=2.5, solid_capstyle="round")
    for limb, chain in limb_chains.items():
        pts = chain[t] + shift
        strip.plot(
            pts[:, 0],
            pts[:, 2],
            "-o",
            color=colours[limb],
            lw=1.8,
            ms=2.5,
            label=limb if legend else None,
        )
    label_z = _strip_top(limb_chains, t)
    if head is not None:
        top = centroids[-1] + head[t]
        strip.plot([centroids[-1][0], top[0]], [centroids[-1][2], top[2]], color="0.3", lw=1.5)
        strip.plot(top[0], top[2], "o", color="0.3", ms=9, mfc="white")
        label_z = max(label_z, top[2] + 0.1)
    strip.annotate(
        label,
        (torso[:, 0].mean(), label_z),
        ha="center",
        va="bottom",
        fontsize=7,
        color="0.4",
    )


def _draw_heights(
    heights: Axes,
    time: np.ndarray,
    demos: Demonstrations,
    limb_chains: dict[str, np.ndarray],
    colours: dict[str, str],
) -> None:
    """Every marker's height over ``time``, one colour per limb, one dash per marker."""
    limbs = limb_markers(demos.feature_names)
    for limb, chain in limb_chains.items():
        for k, marker in enumerate(limbs[limb], start=1):
            heights.plot(
                time,
                chain[:, k, 2],
                color=colours[limb],
                lw=1.2,
                ls=("-", "--", ":", "-.")[(k - 1) % 4],
                label=f"{limb} {marker}",
            )


def _strip_top(limb_chains: dict[str, np.ndarray], t: int) -> float:
    return float(max(c[t, :, 2].max() for c in limb_chains.values())) + 0.05


#: What a figure calls the position flavour it draws (words, not the feature's code name).
FLAVOUR_WORDS = {
    "pos_abs": "absolute marker positions",
    "pos_rel": "marker positions relative to each limb's base",
}


def _title(demos: Demonstrations, episode: int, flavour: str, every: int) -> str:
    prov = demos.provenance
    trials = prov.get("trials")
    name = trials[episode] if isinstance(trials, list) and episode < len(trials) else ""
    source = prov.get("source", "demonstrations")
    return (
        f"{' '.join(w for w in (source, name) if w)} episode {episode}: "
        f"{len(demos.episodes[episode])} frames at "
        f"dt={demos.dt:g}s ({FLAVOUR_WORDS[flavour]}, every {every} frames)"
    )


def show(
    demos: Demonstrations, path: str | os.PathLike, episode: int = 0, every: int | None = None
) -> str:
    """Draw episode ``episode`` of ``demos`` and save it as a PNG at ``path``; returns the path."""
    fig = draw(demos, episode, every)
    path = os.fspath(path)
    fig.savefig(path, dpi=110)
    return path
