"""Typed run configuration: defaults from the paper's appendix, overridable from file or CLI.

Every setting is a dataclass field. A JSON file or ``--set section.key=value`` pairs override them;
an unknown key fails with the list of valid keys, and values are converted to the field's type
(``--set sac.batch_size=256``, ``--set rewarder.gradient_penalty=true``).
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coil.rl.sac import SACConfig


@dataclass
class ScheduleConfig:
    """When each part of Algorithm 1 starts (environment steps) and how often things happen.

    Defaults are the authors' schedule (DESIGN §4b): random actions for the first 10 000 steps,
    rewarder-only warm-up until 20 000 steps, then SAC updates; morphologies drawn uniformly
    from the bounds for the first 60 000 steps, then the optimiser takes over.
    """

    total_steps: int = 1_500_000
    episodes_per_morphology: int = 20  # N_ξ
    random_action_steps: int = 10_000
    rewarder_warmup_steps: int = 20_000
    morphology_warmup_steps: int = 60_000
    eval_every_episodes: int = 20
    eval_episodes: int = 10
    checkpoint_every_episodes: int = 20
    max_episode_steps: int | None = None  # None: the task's (1000 cheetah, 300 humanoid)


@dataclass
class RewarderSettings:
    """Rewarder options shared by GAIL, SAIL and PWIL (specific ones go in ``extra``)."""

    batch_size: int = 1024
    updates_per_step: int = 1
    use_transitions: bool = False
    normalize_features: bool = False
    reward_scale: float = 1.0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class PriorSettings:
    """SAIL's policy prior: pre-training budget and weight (paper: VAE scaler 1, 50 K steps)."""

    vae_scaler: float = 1.0
    pretrain_steps: int = 50_000
    vae_epochs: int = 100
    inverse_epochs: int = 30
    inverse_updates_per_step: int = 1


@dataclass
class MetricSettings:
    """How distances are measured: ground cost and the position features' flavour."""

    ground: str = "euclidean"  # W1, the paper's definition; "sqeuclidean" = the authors' code
    positions: str = "norm"
    velocities: str = "rel"


@dataclass
class RunConfig:
    task: str = "cheetah-2to3"
    method: str = "coil"
    seed: int = 0
    device: str = "cpu"
    # Torch threads on CPU. Small networks run fastest on one thread, and many threads spinning
    # for a busy core slow every update tens of times; raise it only on an idle many-core host.
    threads: int | None = 1
    replay_capacity: int = 1_500_000
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    rewarder: RewarderSettings = field(default_factory=RewarderSettings)
    prior: PriorSettings = field(default_factory=PriorSettings)
    metric: MetricSettings = field(default_factory=MetricSettings)
    optimizer: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["sac"] = self.sac.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        config = cls()
        apply_overrides(config, _flatten(d))
        return config

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> RunConfig:
        try:
            data = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data)


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and key not in ("optimizer", "extra"):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def valid_keys(obj: Any = None, prefix: str = "") -> list[str]:
    """Every settable dotted key of a :class:`RunConfig`."""
    obj = RunConfig() if obj is None else obj
    keys = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            keys.extend(valid_keys(value, f"{prefix}{f.name}."))
        else:
            keys.append(f"{prefix}{f.name}")
    return keys


def _convert(value: Any, hint: Any, key: str) -> Any:
    """Turn a CLI string or JSON value into the field's type."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        return _convert(value, args[0], key)
    if hint is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "1", "yes", "on"):
            return True
        if isinstance(value, str) and value.lower() in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"{key}: expected true or false, got {value!r}")
    if hint in (int, float, str):
        try:
            if hint is int:
                number = float(value)  # accepts "1e5" and "100_000"
                if not number.is_integer():
                    raise ValueError
                return int(number)
            return hint(value)
        except (TypeError, ValueError):
            raise ValueError(f"{key}: expected {hint.__name__}, got {value!r}") from None
    if origin is tuple:
        if isinstance(value, str):
            value = [v for v in value.replace("(", "").replace(")", "").split(",") if v.strip()]
        inner = typing.get_args(hint)[0]
        return tuple(_convert(v, inner, key) for v in value)
    if origin is dict or hint is dict:
        if isinstance(value, str):
            value = json.loads(value)
        if not isinstance(value, dict):
            raise ValueError(f"{key}: expected a JSON object, got {value!r}")
        return value
    return value


def apply_overrides(config: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """Set dotted keys on ``config`` in place; unknown keys list the valid ones."""
    keys = valid_keys(config)
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if (
            key not in keys
            and not (head in ("optimizer",) and rest)
            and not (key.startswith("rewarder.extra.") and len(key.split(".")) == 3)
        ):
            raise ValueError(
                f"unknown configuration key {key!r}; valid keys: {', '.join(keys)} "
                "(and optimizer.<name>, rewarder.extra.<name>)"
            )
        target: Any = config
        parts = key.split(".")
        for part in parts[:-1]:
            target = target[part] if isinstance(target, dict) else getattr(target, part)
        last = parts[-1]
        if isinstance(target, dict):
            target[last] = _parse_loose(value)
            continue
        hints = typing.get_type_hints(type(target))
        setattr(target, last, _convert(value, hints[last], key))
    return config


def _parse_loose(value: Any) -> Any:
    """Free-form values (optimizer/rewarder extras): JSON if it parses, else the string."""
    if not isinstance(value, str):
        return value
    try:
        return json.loads(value)
    except json.JSONDecodeError:
        return value


def parse_set_arguments(pairs: list[str] | None) -> dict[str, str]:
    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep:
            raise ValueError(f"--set expects key=value, got {pair!r}")
        out[key.strip()] = value.strip()
    return out
