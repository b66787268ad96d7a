"""Typed run configuration: defaults from the paper's appendix, overridable from file or CLI.

Every setting is a dataclass field. A JSON file or ``--set section.key=value`` pairs override them;
an unknown key fails with the list of valid keys, and values are converted to the field's type
(``--set sac.batch_size=256``, ``--set rewarder.gradient_penalty=true``).
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coil.errors import ConfigError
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
    """Rewarder options shared by GAIL, SAIL and PWIL (specific ones go in ``extra``).

    ``batch_size`` ``None`` keeps the rewarder's own default (SAIL and PWIL 1024, GAIL 64 as in
    the authors' code); ``updates_per_step`` rewarder updates per environment step, each on a
    fresh imitator batch after the first.
    """

    batch_size: int | None = None
    updates_per_step: int = 1
    use_transitions: bool = False
    normalize_features: bool = False
    reward_scale: float = 1.0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class PriorSettings:
    """SAIL's policy prior: pre-training budget and weight (the authors' settings).

    ``pretrain_steps`` random-action steps (random bodies when co-adapting) train ``g_inv`` for
    ``inverse_epochs``; then the policy's mean is pulled toward the prior's actions on those
    states for ``policy_epochs`` at ``policy_batch_size``. In the loop, ``g_inv`` takes
    ``inverse_updates_per_step`` steps on the imitator's replay batch per environment step.
    """

    vae_scaler: float = 1.0
    pretrain_steps: int = 50_000
    vae_epochs: int = 100
    inverse_epochs: int = 300
    policy_epochs: int = 300
    policy_batch_size: int = 1024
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
    # The learning step: "off" runs the eager reference path (bit-identical to earlier coil);
    # "on" compiles it with torch.compile; "auto" compiles runs long enough to win back the
    # compile time where the step covers the method (coil/experiment/learner.py).
    compile: str = "auto"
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
    def from_dict(cls, d: dict[str, Any], where: str | None = None) -> RunConfig:
        """A config from a (nested) dict; ``where`` (a file name) prefixes any error."""
        if not isinstance(d, dict):
            raise ConfigError(
                f"{where or 'configuration'}: expected a JSON object of settings, "
                f"got {type(d).__name__}"
            )
        config = cls()
        try:
            apply_overrides(config, _flatten(d))
        except ValueError as exc:
            if where is None:
                raise
            raise ConfigError(f"{where}: {exc}") from None
        return config

    def save(self, path: str | Path) -> None:
        """Write ``path`` atomically (a temporary file, then a rename)."""
        from coil.experiment.manifest import write_bytes_atomic

        write_bytes_atomic(path, json.dumps(self.to_dict(), indent=2).encode())

    @classmethod
    def load(cls, path: str | Path) -> RunConfig:
        return cls.from_dict(read_config_file(path), where=str(path))

    def rewarder_options(self) -> dict[str, Any]:
        """Keyword arguments for the selected method's rewarder
        (``make_rewarder(get_method(method).rewarder, feat_dim, **kw)``).

        Seed- and device-free (the loop adds ``seed=``, ``device=`` and SAIL's ``act_dim``,
        ``xi_dim``, ``vae_scaler``); ``batch_size`` only when set (None keeps the rewarder's own
        default, GAIL 64). A new dict each call.
        """
        r = self.rewarder
        kw: dict[str, Any] = {
            "use_transitions": r.use_transitions,
            "normalize_features": r.normalize_features,
            "reward_scale": r.reward_scale,
            **r.extra,
        }
        if r.batch_size is not None:
            kw["batch_size"] = r.batch_size
        return kw

    def optimizer_options(self) -> dict[str, Any]:
        """Keyword arguments for the selected method's morphology optimiser constructor
        (``make_optimizer(get_method(method).optimizer, space, seed=seed, **kw)``); seed-free,
        the loop adds ``seed=`` (and ``device=`` for ``qfunction``). A new dict each call."""
        return dict(self.optimizer)

    def validate(self, check_device: bool = True) -> RunConfig:
        """Check every setting (see :data:`CONSTRAINTS`), the task, the method, the optimiser's
        options and (``check_device``) that the device exists here; returns ``self``."""
        validate_config(self, check_device=check_device)
        return self


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The JSON object of a ``--config`` file (or a run's ``config.json``), unconverted."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path} is a directory; expected a JSON file of settings")
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such configuration file") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text (JSON) file") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: expected a JSON object of settings, got a {type(data).__name__}"
        )
    return data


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
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    if hint in (int, float, str):
        try:
            if hint is int:
                number = float(value)  # accepts "1e5" and "100_000"
                if not number.is_integer():
                    raise ValueError
                return int(number)
            return hint(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{key}: expected {hint.__name__}, got {value!r}") from None
    if origin is tuple:
        if isinstance(value, str):
            value = [v for v in value.replace("(", "").replace(")", "").split(",") if v.strip()]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        inner = typing.get_args(hint)[0]
        return tuple(_convert(v, inner, key) for v in value)
    if origin is dict or hint is dict:
        if isinstance(value, str):
            try:
                value = json.loads(value)
            except json.JSONDecodeError:
                raise ConfigError(f"{key}: expected a JSON object, got {value!r}") from None
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a JSON object, got {value!r}")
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
            raise ConfigError(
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
        converted = _convert(value, hints[last], key)
        check_setting(key, converted)
        setattr(target, last, converted)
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
            raise ConfigError(f"--set expects key=value, got {pair!r}")
        out[key.strip()] = value.strip()
    return out


# --------------------------------------------------------------------------------- validation
def _int_at_least(low: int, optional: bool = False):
    def check(v: Any) -> bool:
        if v is None:
            return optional
        return isinstance(v, int) and not isinstance(v, bool) and v >= low

    text = f"an integer ≥ {low}" + (" or none" if optional else "")
    return check, text


def _float_in(low: float, high: float, low_open: bool = False, optional: bool = False):
    def check(v: Any) -> bool:
        if v is None:
            return optional
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            return False
        return (v > low if low_open else v >= low) and v <= high

    bracket = "(" if low_open else "["
    text = f"a finite number in {bracket}{low:g}, {high:g}]" + (" or none" if optional else "")
    return check, text


def _one_of(*choices: str):
    return (lambda v: v in choices), "one of " + ", ".join(repr(c) for c in choices)


MAX_SEED = 2**31 - 1
INF = float("inf")
CONSTRAINTS: dict[str, tuple[Any, str]] = {
    "seed": (
        (lambda v: isinstance(v, int) and 0 <= v <= MAX_SEED),
        f"an integer in [0, {MAX_SEED}]",
    ),
    "threads": _int_at_least(1, optional=True),
    "compile": _one_of("auto", "on", "off"),
    "replay_capacity": _int_at_least(1),
    "schedule.total_steps": _int_at_least(1),
    "schedule.episodes_per_morphology": _int_at_least(1),
    "schedule.random_action_steps": _int_at_least(0),
    "schedule.rewarder_warmup_steps": _int_at_least(0),
    "schedule.morphology_warmup_steps": _int_at_least(0),
    "schedule.eval_every_episodes": _int_at_least(1),
    "schedule.eval_episodes": _int_at_least(1),
    "schedule.checkpoint_every_episodes": _int_at_least(1),
    "schedule.max_episode_steps": _int_at_least(1, optional=True),
    "sac.batch_size": _int_at_least(1),
    "sac.gamma": _float_in(0.0, 1.0),
    "sac.lr": _float_in(0.0, INF, low_open=True),
    "sac.tau": _float_in(0.0, 1.0, low_open=True),
    "sac.critic_weight_decay": _float_in(0.0, INF),
    "sac.updates_per_step": _int_at_least(1),
    "sac.target_entropy": _float_in(-INF, INF, optional=True),
    "sac.init_alpha": _float_in(0.0, INF, low_open=True),
    "sac.n_critics": _int_at_least(1),
    "sac.hidden_sizes": (
        (lambda v: len(v) > 0 and all(isinstance(h, int) and h >= 1 for h in v)),
        "a non-empty list of layer widths ≥ 1",
    ),
    "sac.hidden_dtype": _one_of("float32", "bfloat16"),
    "sac.seed": ((lambda v: v is None or 0 <= v <= MAX_SEED), f"an integer in [0, {MAX_SEED}]"),
    "sac.num_threads": _int_at_least(1, optional=True),
    "rewarder.batch_size": _int_at_least(1, optional=True),
    "rewarder.updates_per_step": _int_at_least(1),
    "rewarder.reward_scale": _float_in(-INF, INF),
    "prior.vae_scaler": _float_in(0.0, INF),
    "prior.pretrain_steps": _int_at_least(0),
    "prior.vae_epochs": _int_at_least(0),
    "prior.inverse_epochs": _int_at_least(0),
    "prior.inverse_updates_per_step": _int_at_least(1),
    "prior.policy_epochs": _int_at_least(0),
    "prior.policy_batch_size": _int_at_least(1),
    "metric.ground": _one_of("euclidean", "sqeuclidean"),
    "metric.positions": _one_of("norm", "rel", "abs"),
    "metric.velocities": (
        (lambda v: v is None or v in ("rel", "abs")),
        "one of 'rel', 'abs' or none",
    ),
}


def check_setting(key: str, value: Any) -> None:
    """Refuse a value :data:`CONSTRAINTS` does not allow, naming the setting and the rule."""
    rule = CONSTRAINTS.get(key)
    if rule is not None and not rule[0](value):
        raise ConfigError(f"{key} = {value!r} is not allowed; expected {rule[1]}")


def _get(config: Any, key: str) -> Any:
    target = config
    for part in key.split("."):
        if not hasattr(target, part):
            return _MISSING
        target = getattr(target, part)
    return target


_MISSING = object()


def check_device(device: str, name: str = "device") -> str:
    """Refuse a device torch does not know or this machine does not have."""
    import torch

    allowed = "cpu, cuda or cuda:N (with a CUDA GPU), mps (Apple GPU)"
    what = f"{name} {device}" if name.startswith("--") else f"{name} = {device!r}"
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ConfigError(f"{what} is not a device; expected {allowed}") from None
    if dev.type == "cpu":
        return device
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = f"CUDA {torch.version.cuda}" if torch.version.cuda else "a CPU-only build"
            raise ConfigError(
                f"{what}, but CUDA is not available on this machine (torch "
                f"{torch.__version__}, {build}); use cpu"
            )
        count = torch.cuda.device_count()
        if dev.index is not None and dev.index >= count:
            raise ConfigError(f"{what}, but this machine has {count} CUDA device(s)")
        return device
    if dev.type == "mps":
        if not torch.backends.mps.is_available():
            raise ConfigError(f"{what}, but MPS is not available on this machine")
        return device
    raise ConfigError(f"{what} is not supported; expected {allowed}")


def _check_options(name: str, cls: Any, options: dict[str, Any], key: str) -> None:
    """Refuse keyword options ``cls`` does not take (instead of a TypeError mid-run)."""
    params = inspect.signature(cls).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    accepted = [
        n
        for n, p in params.items()
        if n not in ("space", "self", "seed") and p.kind is not p.VAR_POSITIONAL
    ]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ConfigError(
            f"{key}.{unknown[0]} is not an option of the {name!r} optimiser; valid: "
            f"{', '.join(accepted) or '(none)'}"
        )


def validate_config(config: RunConfig, check_device: bool = True) -> None:
    """Every check of :meth:`RunConfig.validate`."""
    from coil.experiment.tasks import METHODS, get_task

    try:
        get_task(config.task)  # a registered task, or a robot given by MJCF + body file
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if config.method not in METHODS:
        raise ConfigError(f"unknown method {config.method!r}; valid methods: {', '.join(METHODS)}")
    for key in CONSTRAINTS:
        value = _get(config, key)
        if value is not _MISSING:
            check_setting(key, value)
    if not isinstance(config.optimizer, dict):
        raise ConfigError(f"optimizer must be a JSON object, got {config.optimizer!r}")
    if not isinstance(config.rewarder.extra, dict):
        raise ConfigError(f"rewarder.extra must be a JSON object, got {config.rewarder.extra!r}")
    from coil.morpho import OPTIMIZERS

    opt = METHODS[config.method].optimizer
    if opt in OPTIMIZERS:
        _check_options(opt, OPTIMIZERS[opt], config.optimizer, "optimizer")
    if check_device:
        _check_device(config.device)
    elif not isinstance(config.device, str) or not config.device:
        raise ConfigError(f"device = {config.device!r} is not a device name")


_check_device = check_device
