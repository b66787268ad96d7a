"""What a setting may be, and the checks of a whole run's settings.

Each field states its rule where it is declared (``setting(default, rule, help)``: the rule is
field metadata); :func:`check_rules` applies them, naming the key, the value and what is
allowed. A component's own checks stay the component's (a rewarder config's ``__post_init__``:
:func:`check_rewarder_options` runs them). The rest are checks across settings: the task and
method exist, a pinned body or probes suit the method, a batch fits the replay.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from coil.config.keys import get, settings
from coil.errors import ConfigError, quote
from coil.imitation import REWARDERS
from coil.tasks import Method, get_method, get_task

MAX_SEED = 2**31 - 1
INF = float("inf")


@dataclass(frozen=True)
class Rule:
    """A value test and how the error message words what it allows."""

    allows: Callable[[Any], bool]
    text: str


def setting(default: Any, rule: Rule | None = None, help: str = "") -> Any:  # noqa: A002
    """A dataclass field with its default, its rule and its ``--help`` line."""
    return dataclasses.field(default=default, metadata={"rule": rule, "help": help})


def at_least(low: int, optional: bool = False) -> Rule:
    """An integer ≥ ``low`` (or None, if ``optional``)."""

    def allows(v: Any) -> bool:
        if v is None:
            return optional
        return isinstance(v, int) and not isinstance(v, bool) and v >= low

    return Rule(allows, f"an integer ≥ {low}" + (" or none" if optional else ""))


def number_in(low: float, high: float, low_open: bool = False, optional: bool = False) -> Rule:
    """A finite number in ``[low, high]`` (``(low, high]`` if ``low_open``; None if optional)."""

    def allows(v: Any) -> bool:
        if v is None:
            return optional
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return False
        return (v > low if low_open else v >= low) and v <= high

    bracket = "(" if low_open else "["
    text = f"a finite number in {bracket}{low:g}, {high:g}]" + (" or none" if optional else "")
    return Rule(allows, text)


def one_of(*choices: str, optional: bool = False) -> Rule:
    """One of ``choices`` (or None, if ``optional``)."""
    text = "one of " + ", ".join(repr(c) for c in choices) + (" or none" if optional else "")
    return Rule(lambda v: (v is None and optional) or v in choices, text)


SEED = Rule(lambda v: v is None or 0 <= v <= MAX_SEED, f"an integer in [0, {MAX_SEED}]")
#: The widest hidden layer and the most layers a network may have: a 100 000-wide layer is
#: 10¹⁰ weights (40 GB), found only when torch allocates it.
MAX_WIDTH = 8192
MAX_LAYERS = 64
LAYERS = Rule(
    lambda v: (
        0 < len(v) <= MAX_LAYERS
        and all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= MAX_WIDTH for h in v)
    ),
    f"a list of 1 to {MAX_LAYERS} layer widths, each in [1, {MAX_WIDTH}]",
)


def cores() -> int:
    """The CPU cores this process may use (the most threads a setting may ask for)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


#: Torch threads: at most the cores there are (more only contend for them).
THREADS = Rule(
    lambda v: (
        v is None or (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= max(cores(), 1))
    ),
    f"an integer in [1, {cores()}] (the cores here) or none",
)


def check_setting(key: str, value: Any, rule: Rule | None) -> None:
    """Refuse a value ``rule`` does not allow, naming the setting and the rule."""
    if rule is not None and not rule.allows(value):
        raise ConfigError(f"{key} = {quote(value)} is not allowed; expected {rule.text}")


def check_rules(config: Any, keys: Iterable[str] | None = None) -> None:
    """Every rule of the dataclass tree ``config`` (only those of ``keys``, if given)."""
    known = settings(type(config))
    for key in known if keys is None else keys:
        if key in known:
            check_setting(key, get(config, key), known[key].rule)


# --------------------------------------------------------------------- across settings
def check_task_and_method(task: str, method: str) -> Method:
    """A registered task (or a robot given by files) and a named or composed method."""
    try:
        get_task(task)
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return get_method(method)


def check_rewarder_options(rewarder: str, options: dict[str, Any]) -> int | None:
    """The rewarder config's own checks (GAIL's dropout range, ...) on ``options``; returns
    the batch it will train on (None for a rewarder not registered)."""
    if rewarder not in REWARDERS:
        return None
    for key, value in options.items():  # its networks' widths, as SAC's (sac.hidden_sizes)
        if key.endswith("hidden") and isinstance(value, list | tuple):
            check_setting(f"{rewarder}.{key}", tuple(value), LAYERS)
    config_cls = REWARDERS[rewarder].config_cls
    names = {f.name for f in dataclasses.fields(config_cls)}
    try:
        config = config_cls(**{k: v for k, v in options.items() if k in names})
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{rewarder}: {' '.join(str(exc).split())}") from None
    return getattr(config, "batch_size", None)


def check_pinned_body(morphology: str | None, method: Method, task: str) -> None:
    """A pinned body is for a method without adaptation, in the task's parameters."""
    if morphology is None:
        return
    if method.adapts_morphology:
        raise ConfigError(
            f"morphology = {morphology!r} pins the body, but method {method.name!r} adapts it; "
            "pin the body of a method without adaptation (sail, gail, pwil)"
        )
    try:
        get_task(task).space.parse(morphology, "morphology")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def check_probes(bodies: int, method: Method) -> None:
    """Probes need candidate bodies, which only a method that adapts the body has."""
    if bodies and not method.adapts_morphology:
        raise ConfigError(
            f"probe.bodies = {bodies} probes candidate bodies, but method {method.name!r} keeps "
            "one body; set probe.bodies=0 or use a method that adapts it"
        )


def check_batch_fits(name: str, batch: int | None, replay: int, why: str) -> None:
    """Refuse a batch the replay can never fill: the learning step waits for one, so the run
    would end without a single update. ``why``: how the replay's size came about."""
    if isinstance(batch, int) and batch > replay:
        raise ConfigError(
            f"{name} = {batch:,} is larger than the replay buffer ({replay:,} transitions: "
            f"{why}), so no update would ever run; expected ≤ {replay:,}"
        )
