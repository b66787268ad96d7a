"""How every figure of coil names and colours things: one table, so ``coil plot``, the
reproduction's figures and the studies' figures print a method in the same colour, a parameter
and a distance in the same words and environment steps with the same ticks.

Words, not code names: a body parameter is what its robot says it is
(:attr:`~coil.robots.morphology.MorphologySpace.descriptions`, e.g. "back thigh half-length")
with its unit; a distance says which distance, to what, on which features; a robot given by
files is called by its name, not by the path of its body file.
"""

from __future__ import annotations

import functools
import zlib
from pathlib import Path

from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.ticker import EngFormatter

from coil.imitation import rewarder_names
from coil.morpho import OPTIMIZERS
from coil.robots.mjcf import load_body
from coil.robots.morphology import MorphologySpace
from coil.tasks import BODY_TASK_SEPARATOR, METHODS, get_method

ENV_STEPS = "environment steps"
SEED_STYLES = ("-", "--", ":", "-.")  # line style per seed of a method
SEED_MARKERS = ("o", "s", "^", "D")  # marker per seed of a method
BASELINE_LABEL = "W₁ between demonstration episodes"
DEFAULT_BODY_LABEL = "default body"

#: The named methods' colours (``tab10`` by index), fixed once so that a method added to the
#: registry, or a registry reordered, never recolours a published figure.
_PINNED = {
    "coil": 0,
    "sail": 1,
    "gail": 2,
    "coil-rs": 3,
    "coil-gail": 4,
    "coil-pwil": 5,
    "pwil": 6,
    "coil-probe": 7,
    "coil-cmaes": 8,
    "qfunc": 9,
}
_UNIT_WORDS = {"m": "m", "x": "× default"}
_POSITION_WORDS = {
    "norm": "marker positions, normalised",
    "rel": "marker positions relative to the torso",
    "abs": "marker positions, absolute",
}


def method_colour(method: str) -> tuple[float, float, float, float]:
    """A method's colour in every figure: the paper's and coil's named methods from a fixed
    table (``tab10``); any other rewarder × optimiser pair by the places of its two parts in
    their registries (``tab20b``); a name this coil does not know (a run of an older one, a
    named method added since) by a hash of the name (``tab20b``)."""
    if method in _PINNED:
        return colormaps["tab10"](_PINNED[method])
    try:
        if method in METHODS:
            raise ValueError(method)  # named but unpinned: by its name, never another's pair
        pair = get_method(method)
        rewarders, optimizers = list(rewarder_names()), list(OPTIMIZERS)
        index = rewarders.index(pair.rewarder) * len(optimizers) + optimizers.index(pair.optimizer)
    except ValueError:
        index = zlib.crc32(method.encode())
    return colormaps["tab20b"](index % 20)


def seed_colour(method: str, j: int) -> tuple[float, float, float, float]:
    """The colour of a method's ``j``-th seed where seeds share a panel: the method's colour,
    then darker and lighter shades of it, so the method stays recognisable and seeds apart."""
    mixes = ((0.0, 0.0), (0.0, 0.35), (1.0, 0.45), (0.0, 0.6), (1.0, 0.7))
    towards, amount = mixes[j % len(mixes)]
    r, g, b, a = method_colour(method)
    return tuple(c + (towards - c) * amount for c in (r, g, b)) + (a,)


def seeds_text(n: int) -> str:
    """What a method's line is over its ``n`` seeds (a band is drawn only for more than one)."""
    return "1 seed" if n == 1 else f"mean ± std of {n} seeds"


def parameter_label(space: MorphologySpace, i: int) -> str:
    """Parameter ``i`` of ``space`` in words with its unit (``back thigh half-length (m)``);
    a space without descriptions gives its name, underscores as spaces, and what its unit says
    it is (a length or a scale)."""
    unit = space.units[i]
    if space.descriptions:
        words = space.descriptions[i]
    else:
        kind = {"m": " length", "x": " scale"}.get(unit, "")
        words = space.names[i].replace("_", " ") + kind
    return f"{words} ({_UNIT_WORDS.get(unit, unit)})"


def distance_label(ground: str, positions: str) -> str:
    """Axis label naming the distance, to what, on which features, and its unit."""
    symbol, power = {"euclidean": ("W₁", ""), "sqeuclidean": ("W₂²", "²")}.get(ground, ("W", ""))
    unit = "" if positions == "norm" else f" (m{power})"
    words = _POSITION_WORDS.get(positions, f"marker positions ({positions})")
    cost = "" if ground in ("euclidean", "sqeuclidean") else f"; {ground} ground cost"
    return f"{symbol} to the demonstrations{unit}\n({words}{cost})"


@functools.lru_cache(maxsize=32)
def task_title(task: str) -> str:
    """What a figure calls ``task``: its name, or for a robot given by files
    (``MJCF::BODY.toml``) the robot's name from its body file (the file's stem where the file
    cannot be read here)."""
    mjcf, sep, body = task.rpartition(BODY_TASK_SEPARATOR)
    if not sep and not task.endswith(".toml"):
        return task
    try:
        return load_body(body, mjcf=mjcf or None).name
    except (OSError, ValueError):  # a title only: a moved or broken body file still plots
        return Path(body).stem


def steps_axis(ax: Axes) -> None:
    """Environment steps on ``ax``'s x axis, ticks as 20k, 40k, ... in every figure."""
    ax.set_xlabel(ENV_STEPS)
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
