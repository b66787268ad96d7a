"""Typed run configuration: defaults from the paper's appendix, overridable from file or CLI.

One :class:`RunConfig` is composed of sections, each a dataclass::

    {"task": "cheetah-2to3", "method": "coil", "seed": 0, "device": "cpu", "threads": 1,
     "replay_capacity": 1500000, "compile": "auto",
     "schedule": {...},            # ScheduleConfig: when each phase of Algorithm 1 starts
     "sac": {...},                 # coil.rl.sac.SACConfig
     "rewarder": {...},            # RewarderSettings: options every rewarder shares
     "prior": {...}, "metric": {...}, "probe": {...},
     "gail": {...}, "sail": {...}, "pwil": {...},     # each rewarder's own options
     "bo": {...}, "hillclimb": {...}, "cmaes": {...}, "qfunction": {...}}  # each optimiser's

A rewarder's section holds the fields of its config dataclass (``GAILConfig``, ``SAILConfig``,
``PWILConfig``) other than the shared :class:`coil.imitation.base.RewarderConfig` ones (those are
``rewarder.*``) and those the ``prior`` section owns (``vae_scaler``). An optimiser's section holds
its constructor's keyword options (types and defaults from the signature, help from its
docstring's ``Args:``), without ``space``, ``seed``, ``device`` and non-JSON values. Both are
derived from the registries, so a new rewarder or optimiser file gets its section with no edit
here. Only the selected method's sections reach the run: :meth:`RunConfig.rewarder_options` and
:meth:`RunConfig.optimizer_options`.

A JSON, TOML or YAML file or ``--set section.key=value`` pairs override the defaults; an unknown key
fails with the list of valid keys. Old files (``"optimizer": {...}``,
``"rewarder": {"extra": {...}}``, as in docs/results/*/config.json) load onto the selected
method's sections. Overrides make a new config (:meth:`RunConfig.with_overrides`,
:meth:`RunConfig.replace`); nothing here changes a caller's config.

Parsing and ``--help`` come from **jsonargparse** (chosen over tyro): it is argparse underneath,
so it fits the existing ``coil`` sub-commands, and with ``exit_on_error=False`` it raises an
exception we turn into coil's one-line errors, where tyro prints its own multi-line report and
exits; its nested keys are our dotted keys with underscores kept (``--sac.batch_size``, what
``--set sac.batch_size=...`` already said; tyro hyphenates and takes lists as several tokens); it
loads whole nested dicts (``parse_object``, for config.json files and the old-format mapping);
and it reads field help from Google-style ``Args:``/``Attributes:`` docstrings, the style coil's
components already use. ``--set a.b=c`` is translated onto its ``--a.b c`` arguments.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import json
import math
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coil.errors import ConfigError, quote
from coil.rl.sac import SACConfig

# The sections and RunConfig are frozen dataclasses: a config is changed by making a new one
# (``with_overrides``/``replace``), never in place.
FROZEN = True


@dataclass(frozen=FROZEN)
class ScheduleConfig:
    """When each part of Algorithm 1 starts (environment steps) and how often things happen.

    Defaults are the authors' schedule (DESIGN §4b): random actions for the first 10 000 steps,
    rewarder-only warm-up until 20 000 steps, then SAC updates; morphologies drawn uniformly
    from the bounds for the first 60 000 steps, then the optimiser takes over.

    Args:
        total_steps: environment steps of the whole run (paper: 1.5 M).
        episodes_per_morphology: episodes each morphology is trained for (N_ξ).
        random_action_steps: steps of uniformly random actions at the start.
        rewarder_warmup_steps: steps until SAC starts updating (only the rewarder trains before).
        morphology_warmup_steps: steps of uniformly drawn morphologies before the optimiser.
        eval_every_episodes: episodes between two evaluations.
        eval_episodes: deterministic episodes per evaluation.
        checkpoint_every_episodes: episodes between two checkpoints.
        max_episode_steps: episode length cap; none = the task's (1000 cheetah, 300 humanoid).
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


@dataclass(frozen=FROZEN)
class RewarderSettings:
    """Rewarder options shared by GAIL, SAIL and PWIL (each one's own are in its section).

    Args:
        batch_size: batch of each rewarder update; none keeps the rewarder's own default
            (SAIL and PWIL 1024, GAIL 64 as in the authors' code).
        updates_per_step: rewarder updates per environment step, each on a fresh imitator batch
            after the first.
        use_transitions: score (φ(s), φ(s')) instead of φ(s') alone (paper: false).
        normalize_features: standardise the rewarder's inputs with the demonstrations' mean/std.
        reward_scale: a constant multiplier applied to every reward.
    """

    batch_size: int | None = None
    updates_per_step: int = 1
    use_transitions: bool = False
    normalize_features: bool = False
    reward_scale: float = 1.0


@dataclass(frozen=FROZEN)
class PriorSettings:
    """SAIL's policy prior: pre-training budget and weight (the authors' settings).

    ``pretrain_steps`` random-action steps (random bodies when co-adapting) train ``g_inv`` for
    ``inverse_epochs``; then the policy's mean is pulled toward the prior's actions on those
    states for ``policy_epochs`` at ``policy_batch_size``. In the loop, ``g_inv`` takes
    ``inverse_updates_per_step`` steps on the imitator's replay batch per environment step.

    Args:
        vae_scaler: weight of the prior's term in the policy loss (SAIL's ``vae_scaler``).
        pretrain_steps: random-action steps collected to pre-train the prior.
        vae_epochs: epochs of the next-state VAE on the demonstrations.
        inverse_epochs: epochs of the inverse-dynamics model g_inv on the pre-training steps.
        policy_epochs: epochs pulling the policy's mean toward the prior's actions.
        policy_batch_size: batch of those policy epochs.
        inverse_updates_per_step: g_inv updates per environment step in the loop.
    """

    vae_scaler: float = 1.0
    pretrain_steps: int = 50_000
    vae_epochs: int = 100
    inverse_epochs: int = 300
    policy_epochs: int = 300
    policy_batch_size: int = 1024
    inverse_updates_per_step: int = 1


@dataclass(frozen=FROZEN)
class MetricSettings:
    """How distances are measured: ground cost and the position features' flavour.

    Args:
        ground: ground cost of W: euclidean (W1, the paper's definition) or sqeuclidean (W2²,
            the authors' code).
        positions: position features: norm, rel or abs.
        velocities: velocity features: rel, abs or none.
    """

    ground: str = "euclidean"  # W1, the paper's definition; "sqeuclidean" = the authors' code
    positions: str = "norm"
    velocities: str = "rel"


@dataclass(frozen=FROZEN)
class ProbeSettings:
    """Probe episodes (issue 23): between training blocks, the optimiser names candidate bodies
    and the current policy runs deterministic episodes on each, with no learning and nothing
    stored; their distances join the optimiser's history as probe observations, and the next
    training body is chosen from that enlarged history. Off unless the method turns them on
    (``coil-probe``: 4 bodies) or ``probe.bodies`` is set: the evidence run is pending.

    Args:
        bodies: candidate bodies probed after a block the optimiser follows (0: no probes); none
            takes the method's (coil-probe 4, every other method 0).
        episodes: deterministic episodes of the current policy on each candidate (their mean
            distance is the probe's y).
        every: optimiser blocks between two probe rounds (1: after every block).
    """

    bodies: int | None = None
    episodes: int = 1
    every: int = 1


# ------------------------------------------------------------------------ component sections
_PLAIN = (bool, int, float, str)
# Keyword arguments the run supplies itself, never a setting of an optimiser's section.
_SUPPLIED = ("self", "space", "seed", "device")


def _is_plain(hint: Any) -> bool:
    """A type a JSON file and ``--set`` can spell: bool/int/float/str, optional, or tuples."""
    if hint in _PLAIN:
        return True
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return len(rest) == 1 and _is_plain(rest[0])
    if origin is tuple:
        return all(a is Ellipsis or a in _PLAIN for a in args)
    return False


def _param_docs(obj: Any) -> dict[str, str]:
    """``name: description`` of a Google-style ``Args:`` section (``a, b: ...`` gives both)."""
    import docstring_parser

    out: dict[str, str] = {}
    for p in docstring_parser.parse(inspect.getdoc(obj) or "").params:
        for name in p.arg_name.split(","):
            out[name.strip()] = " ".join((p.description or "").split())
    return out


def _section(name: str, fields_: list[tuple[str, Any, Any]], doc: str, docs: dict) -> type:
    """A frozen dataclass named ``name`` with ``(field, type, default)`` and an ``Args:`` doc."""
    args = "".join(f"\n    {f}: {docs[f]}" for f, _, _ in fields_ if docs.get(f))
    cls = dataclasses.make_dataclass(
        name,
        [(f, hint, field(default=default)) for f, hint, default in fields_],
        frozen=True,
        namespace={"__doc__": doc + (f"\n\nArgs:{args}\n" if args else "")},
    )
    cls.__module__ = __name__
    return cls


@functools.cache
def rewarder_sections() -> dict[str, type]:
    """Rewarder name → its section: its config's own fields (not the shared or prior ones)."""
    from coil.imitation.base import REWARDERS, RewarderConfig

    shared = {f.name for f in dataclasses.fields(RewarderConfig)}
    owned = shared | {f.name for f in dataclasses.fields(PriorSettings)}
    out = {}
    for name, cls in sorted(REWARDERS.items()):
        config_cls = cls.config_cls
        hints = typing.get_type_hints(config_cls)
        default = config_cls()
        fields_ = [
            (f.name, hints[f.name], getattr(default, f.name))
            for f in dataclasses.fields(config_cls)
            if f.name not in owned and _is_plain(hints[f.name])
        ]
        if fields_:
            doc = (inspect.getdoc(config_cls) or f"{name} options.").split("\n\n")[0]
            out[name] = _section(f"{config_cls.__name__}Section", fields_, doc, {})
    return out


@functools.cache
def optimizer_sections() -> dict[str, type]:
    """Optimiser name → its section: its constructor's keyword options."""
    from coil.morpho import OPTIMIZERS

    out = {}
    for name, cls in sorted(OPTIMIZERS.items()):
        hints = typing.get_type_hints(cls.__init__)
        params = inspect.signature(cls.__init__).parameters.values()
        fields_ = [
            (p.name, hints[p.name], p.default)
            for p in params
            if p.name not in _SUPPLIED
            and p.default is not inspect.Parameter.empty
            and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
            and _is_plain(hints.get(p.name))
        ]
        if fields_:
            doc = (inspect.getdoc(cls) or f"{name} options.").split("\n\n")[0]
            out[name] = _section(f"{cls.__name__}Config", fields_, doc, _param_docs(cls))
    return out


# --------------------------------------------------------------------------------- RunConfig
@dataclass(frozen=FROZEN)
class _RunConfigBase:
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
    # compile time where the step covers the method (coil/train/compiled_step.py).
    compile: str = "auto"
    # A pinned body for a method without adaptation: "NAME=VALUE,..." (unnamed parameters at
    # the default); None trains on the robot's default body.
    morphology: str | None = None
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    rewarder: RewarderSettings = field(default_factory=RewarderSettings)
    prior: PriorSettings = field(default_factory=PriorSettings)
    metric: MetricSettings = field(default_factory=MetricSettings)
    probe: ProbeSettings = field(default_factory=ProbeSettings)

    # -- what the run reads -------------------------------------------------------------------
    def rewarder_options(self) -> dict[str, Any]:
        """Keyword arguments for the selected method's rewarder
        (``make_rewarder(get_method(method).rewarder, feat_dim, **kw)``).

        The shared ``rewarder.*`` options (``batch_size`` only when set: None keeps the
        rewarder's own default, GAIL 64) and the rewarder's own section. Seed- and device-free:
        the loop adds ``seed=``, ``device=`` and SAIL's ``act_dim``, ``xi_dim`` and
        ``vae_scaler`` (``prior.vae_scaler``). A new dict each call.
        """
        from coil.tasks import get_method

        r = self.rewarder
        kw: dict[str, Any] = {
            "use_transitions": r.use_transitions,
            "normalize_features": r.normalize_features,
            "reward_scale": r.reward_scale,
        }
        section = getattr(self, get_method(self.method).rewarder, None)
        if section is not None:
            kw.update(dataclasses.asdict(section))
        if r.batch_size is not None:
            kw["batch_size"] = r.batch_size
        return kw

    def optimizer_options(self) -> dict[str, Any]:
        """Keyword arguments for the selected method's morphology optimiser constructor
        (``make_optimizer(get_method(method).optimizer, space, seed=seed, **kw)``); seed-free,
        the loop adds ``seed=`` (and ``device=`` for ``qfunction``). A new dict each call."""
        from coil.tasks import get_method

        section = getattr(self, get_method(self.method).optimizer, None)
        return {} if section is None else dataclasses.asdict(section)

    def probe_bodies(self) -> int:
        """Bodies probed per round: ``probe.bodies``, or the method's own when that is none."""
        from coil.tasks import get_method

        if self.probe.bodies is not None:
            return self.probe.bodies
        return get_method(self.method).probe_bodies

    # -- new configs from this one --------------------------------------------------------------
    def with_overrides(self, overrides: dict[str, Any]) -> RunConfig:
        """A new config with dotted keys set (``{"sac.batch_size": 256, "bo.window": "30"}``).

        String values are parsed as on the command line (``"true"``, ``"none"``, ``"64,64"``,
        ``"1e5"``); other values are taken as they are. Old keys (``optimizer.<name>``,
        ``rewarder.extra.<name>``) go to the selected method's sections. An unknown key lists
        the valid ones; a value of the wrong type or outside :data:`CONSTRAINTS` is refused.
        This config is left unchanged.
        """
        method = overrides.get("method", self.method)
        flat = _flatten(_migrate(_nest(overrides), method if isinstance(method, str) else ""))
        _check_keys(flat)
        base = self.to_dict()
        argv: list[str] = []
        hints = _key_types()
        for key, value in flat.items():
            if isinstance(value, str) and hints[key] is not str:
                argv += [f"--cfg.{key}", _cli_value(value, hints[key])]
            else:
                _set_nested(base, key, value)
        config = _parse(base, argv, flat)
        _check_constraints(config, flat)
        return config

    def replace(self, **changes: Any) -> RunConfig:
        """``dataclasses.replace`` of the top-level fields (``config.replace(seed=3)``)."""
        return dataclasses.replace(self, **changes)

    # -- files ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["sac"] = self.sac.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str | None = None) -> RunConfig:
        """A config from a (nested) dict, old format included; ``where`` (a file name)
        prefixes any error."""
        if not isinstance(d, dict):
            raise ConfigError(
                f"{where or 'configuration'}: expected a JSON object of settings, "
                f"got {type(d).__name__}"
            )
        try:
            method = d.get("method", _RunConfigBase.method)
            return RunConfig().with_overrides(
                _flatten(_migrate(d, method if isinstance(method, str) else ""))
            )
        except ValueError as exc:
            if where is None:
                raise
            raise ConfigError(f"{where}: {exc}") from None

    def save(self, path: str | Path) -> None:
        """Write ``path`` atomically (a temporary file, then a rename)."""
        from coil.io import write_bytes_atomic

        write_bytes_atomic(path, json.dumps(self.to_dict(), indent=2).encode())

    @classmethod
    def load(cls, path: str | Path) -> RunConfig:
        return cls.from_dict(read_config_file(path), where=str(path))

    def validate(self, check_device: bool = True) -> RunConfig:
        """Check every setting (see :data:`CONSTRAINTS`), the task, the method, the rewarder's
        options and (``check_device``) that the device exists here; returns ``self``."""
        validate_config(self, check_device=check_device)
        return self


_CORE_DOC = """One run of Algorithm 1: a method on a task, and every setting it uses.

Args:
    task: the task (coil train --task), or MJCF::BODY.toml for a robot given by files.
    method: the method: a rewarder and a morphology optimiser (coil train --method).
    seed: random seed of the run (environments, networks, optimiser).
    device: torch device: cpu, cuda or cuda:N, mps.
    threads: torch threads on CPU (1 is fastest for small networks; none = torch's default).
    replay_capacity: transitions the replay buffer holds.
    compile: the learning step: off (eager reference path), on (torch.compile) or auto.
    morphology: pinned body of a method without adaptation, NAME=VALUE,... (others at the
        default); none: the robot's default body.
"""


def _sections() -> list[tuple[str, type, Any]]:
    sections = {**rewarder_sections(), **optimizer_sections()}
    core = {f.name for f in dataclasses.fields(_RunConfigBase)}
    clash = sorted(core & set(sections))
    if clash:
        raise RuntimeError(f"a component is named like a RunConfig field: {clash}")
    return [(name, cls, field(default_factory=cls)) for name, cls in sections.items()]


RunConfig = dataclasses.make_dataclass(
    "RunConfig",
    _sections(),
    bases=(_RunConfigBase,),
    frozen=FROZEN,
    namespace={"__doc__": _CORE_DOC},
)
RunConfig.__module__ = __name__
if typing.TYPE_CHECKING:  # the sections are added from the registries above
    RunConfig = _RunConfigBase  # noqa: F811


# --------------------------------------------------------------------------------- parsing
@functools.cache
def _parser():
    """The jsonargparse parser of a RunConfig under ``cfg`` (built once)."""
    import warnings

    from jsonargparse import ArgumentParser

    parser = ArgumentParser(exit_on_error=False, prog="coil")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parser.add_class_arguments(RunConfig, "cfg", as_group=True)
    return parser


def _parse(base: dict[str, Any], argv: list[str], given: dict[str, Any]) -> RunConfig:
    """A RunConfig from nested values ``base`` then command-line ``argv`` (library-parsed)."""
    from jsonargparse import ArgumentError

    parser = _parser()
    try:
        ns = parser.parse_object({"cfg": base})
        if argv:
            ns = parser.parse_args(argv, namespace=ns)
        return parser.instantiate(ns).cfg
    except ArgumentError as exc:
        raise _type_error(str(exc), given) from None
    except (TypeError, ValueError) as exc:  # a component config's own check
        raise ConfigError(" ".join(str(exc).split())) from None


def _type_error(message: str, given: dict[str, Any]) -> ConfigError:
    """The library's (multi-line) error as coil's one line: key, expected type, value."""
    match = re.search(r'key "cfg\.([\w.]+)"', message)
    if match and match.group(1) in given:
        key = match.group(1)
        return ConfigError(
            f"{key}: expected {_describe(_key_types()[key])}, got {quote(given[key])}"
        )
    return ConfigError(f"invalid settings: {' '.join(message.split())[:300]}")


def _describe(hint: Any) -> str:
    if hint is bool:
        return "true or false"
    if hint in _PLAIN:
        return hint.__name__
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return f"{_describe(rest[0])} or none"
    if origin is tuple:
        return "a list of " + ", ".join(_describe(a) for a in args if a is not Ellipsis)
    return str(hint)


def _cli_value(text: str, hint: Any) -> str:
    """A ``--set`` string in the library's (YAML) spelling: none → null, 1e5 → 100000 for an
    integer, 64,64 → [64,64] for a list, yes/on/1 → true for a flag."""
    text = text.strip()
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if text.lower() in ("none", "null"):
            return "null"
        hint = next(a for a in args if a is not type(None))
        origin = typing.get_origin(hint)
    if hint is bool:
        low = text.lower()
        if low in ("true", "1", "yes", "on"):
            return "true"
        if low in ("false", "0", "no", "off"):
            return "false"
        return json.dumps(text)  # a string: refused as not a bool
    if hint is int:
        try:
            number = float(text)  # accepts "1e5" and "100_000"
        except ValueError:
            return json.dumps(text)
        return str(int(number)) if number.is_integer() else text
    if origin is tuple and not text.startswith("["):
        items = [v.strip() for v in text.replace("(", "").replace(")", "").split(",")]
        return "[" + ",".join(v for v in items if v) + "]"
    return text


@functools.cache
def _key_types() -> dict[str, Any]:
    """Dotted key → field type, for every settable key."""
    out: dict[str, Any] = {}

    def walk(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            hint = hints[f.name]
            if dataclasses.is_dataclass(hint):
                walk(hint, f"{prefix}{f.name}.")
            else:
                out[f"{prefix}{f.name}"] = hint

    walk(RunConfig, "")
    return out


def valid_keys(obj: Any = None, prefix: str = "") -> list[str]:
    """Every settable dotted key of a :class:`RunConfig`."""
    return list(_key_types())


def _check_keys(flat: dict[str, Any]) -> None:
    keys = _key_types()
    for key in flat:
        if key not in keys:
            raise ConfigError(f"unknown configuration key {key!r}; valid keys: {', '.join(keys)}")


def _check_constraints(config: RunConfig, keys: typing.Iterable[str]) -> None:
    for key in keys:
        if key in CONSTRAINTS:
            check_setting(key, _get(config, key))


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        _set_nested(out, key, value)
    return out


def _set_nested(d: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    for part in parts[:-1]:
        if not isinstance(d.get(part), dict):
            d[part] = {}
        d = d[part]
    d[parts[-1]] = value


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _json_object(value: Any, key: str) -> dict[str, Any]:
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            raise ConfigError(f"{key}: expected a JSON object, got {value!r}") from None
    if not isinstance(value, dict):
        raise ConfigError(f"{key} must be a JSON object, got {value!r}")
    return value


def _migrate(d: dict[str, Any], method: str) -> dict[str, Any]:
    """Old-format settings onto the typed sections of ``method`` (a new dict).

    ``"optimizer": {...}`` goes to the method's optimiser's section and
    ``"rewarder": {"extra": {...}}`` to its rewarder's section (``vae_scaler`` to ``prior``,
    the shared options to ``rewarder``); a key that section lacks lists the valid ones.
    """
    from coil.tasks import get_method

    rewarder = d.get("rewarder")
    if "optimizer" not in d and not (isinstance(rewarder, dict) and "extra" in rewarder):
        return d
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    chosen = get_method(method)
    if "optimizer" in d:
        name = chosen.optimizer
        options = _json_object(d.pop("optimizer"), "optimizer")
        section = optimizer_sections().get(name)
        valid = [f.name for f in dataclasses.fields(section)] if section else []
        for key, value in options.items():
            if key not in valid:
                raise ConfigError(
                    f"optimizer.{key} is not an option of the {name!r} optimiser; valid: "
                    f"{', '.join(valid) or '(none)'} (set as {name}.<option>)"
                )
            d.setdefault(name, {})[key] = value
    if isinstance(d.get("rewarder"), dict) and "extra" in d["rewarder"]:
        name = chosen.rewarder
        options = _json_object(d["rewarder"].pop("extra"), "rewarder.extra")
        section = rewarder_sections().get(name)
        own = [f.name for f in dataclasses.fields(section)] if section else []
        shared = [f.name for f in dataclasses.fields(RewarderSettings)]
        for key, value in options.items():
            if key in own:
                d.setdefault(name, {})[key] = value
            elif key in shared:
                d["rewarder"][key] = value
            elif key == "vae_scaler":
                d.setdefault("prior", {})[key] = value
            else:
                raise ConfigError(
                    f"rewarder.extra.{key} is not an option of the {name!r} rewarder; valid: "
                    f"{', '.join(own + shared)} (set as {name}.<option> or rewarder.<option>)"
                )
    return d


def apply_overrides(config: RunConfig, overrides: dict[str, Any]) -> RunConfig:
    """``config.with_overrides(overrides)``, also copied onto ``config`` in place.

    Deprecated: the in-place copy serves callers not yet converted (coil/train/sweep.py
    ignores the return value); new code uses :meth:`RunConfig.with_overrides`.
    """
    new = config.with_overrides(overrides)
    if not FROZEN:
        for f in dataclasses.fields(new):
            setattr(config, f.name, getattr(new, f.name))
    return new


def parse_set_arguments(pairs: list[str] | None) -> dict[str, str]:
    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep:
            raise ConfigError(f"--set expects key=value, got {pair!r}")
        out[key.strip()] = value.strip()
    return out


def settings_help() -> str:
    """Every setting with its type, default and description, as the library parsed them."""
    parser = _parser()
    types_ = _key_types()
    defaults = _flatten(RunConfig().to_dict())
    lines = [
        "settings (--set KEY=VALUE, repeatable; or the same keys nested in a --config "
        "JSON, TOML or YAML file):"
    ]
    for action in parser._actions:
        key = action.dest.removeprefix("cfg.")
        if key not in types_:
            continue
        text = " ".join((action.help or "").split())
        lines.append(
            f"  {key}={_describe(types_[key]).upper().replace(' ', '_')}"
            f"  (default {json.dumps(defaults[key])})" + (f"  {text}" if text else "")
        )
    return "\n".join(lines)


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The JSON (or, for ``.toml``, TOML; for ``.yaml``/``.yml``, YAML) object of a ``--config``
    file or a run's ``config.json``, unconverted."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path} is a directory; expected a JSON file of settings")
    try:
        with path.open("rb") as f:  # at most the limit: /dev/zero is not read to the end
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such configuration file") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"{path}: larger than {MAX_CONFIG_BYTES // 1024} KiB; a file of settings is a few "
            "KiB (is this the right file?)"
        )
    try:
        text = raw.decode()
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text (JSON) file") from None
    if path.suffix.lower() in (".yaml", ".yml"):
        return _yaml_object(text, path)
    if path.suffix.lower() == ".toml":
        import tomllib

        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from None
    return _settings_mapping(data, path, "a JSON object")


def _settings_mapping(data: Any, path: Path, expected: str) -> dict[str, Any]:
    """``data`` if a file's top level is a mapping of settings, else one line naming the file."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected {expected} of settings, got a {type(data).__name__}")
    return data


def _yaml_object(text: str, path: Path) -> dict[str, Any]:
    """A YAML file's mapping of settings, its plain scalars read as YAML 1.2's core schema.

    PyYAML implements YAML 1.1, where ``compile: off`` is the bool ``False`` (not the setting's
    ``"off"``) and ``1e-6`` is a string (no dot); here only true/false are bools and every
    number JSON spells is a number, so a file means what its JSON twin means.
    """
    import yaml

    class Loader(yaml.SafeLoader):
        yaml_implicit_resolvers = {
            first: [(tag, rx) for tag, rx in resolvers if tag not in _YAML11_TAGS]
            for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
        }

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
        list("tTfF"),
    )  # fmt: skip
    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
                   r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
        list("-+0123456789."),
    )  # fmt: skip
    try:
        data = yaml.load(text, Loader=Loader)  # noqa: S506  (a SafeLoader: no Python objects)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(exc).split())})") from None
    return _settings_mapping(data, path, "a YAML mapping")


_YAML11_TAGS = ("tag:yaml.org,2002:bool", "tag:yaml.org,2002:float")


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
    "probe.bodies": _int_at_least(0, optional=True),
    "probe.episodes": _int_at_least(1),
    "probe.every": _int_at_least(1),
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
        raise ConfigError(f"{key} = {quote(value)} is not allowed; expected {rule[1]}")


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


def validate_config(config: RunConfig, check_device: bool = True) -> None:
    """Every check of :meth:`RunConfig.validate`."""
    from coil.tasks import get_method, get_task

    try:
        get_task(config.task)  # a registered task, or a robot given by MJCF + body file
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    method = get_method(config.method)  # a named method or REWARDER+OPTIMISER
    for key in CONSTRAINTS:
        value = _get(config, key)
        if value is not _MISSING:
            check_setting(key, value)
    from coil.imitation.base import REWARDERS

    rewarder = method.rewarder
    if rewarder in REWARDERS:  # the rewarder config's own checks (GAIL's dropout range, ...)
        config_cls = REWARDERS[rewarder].config_cls
        names = {f.name for f in dataclasses.fields(config_cls)}
        options = {k: v for k, v in config.rewarder_options().items() if k in names}
        try:
            rewarder_config = config_cls(**options)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{rewarder}: {' '.join(str(exc).split())}") from None
        check_batch_sizes(config, getattr(rewarder_config, "batch_size", None))
    if config.morphology is not None:
        if method.adapts_morphology:
            raise ConfigError(
                f"morphology = {config.morphology!r} pins the body, but method {config.method!r} "
                "adapts it; pin the body of a method without adaptation (sail, gail, pwil)"
            )
        try:
            get_task(config.task).space.parse(config.morphology, "morphology")
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    if config.probe_bodies() and not method.adapts_morphology:
        raise ConfigError(
            f"probe.bodies = {config.probe_bodies()} probes candidate bodies, but method "
            f"{config.method!r} keeps one body; set probe.bodies=0 or use a method that adapts it"
        )
    if check_device:
        _check_device(config.device)
    elif not isinstance(config.device, str) or not config.device:
        raise ConfigError(f"device = {config.device!r} is not a device name")


_check_device = check_device


# --------------------------------------------------------------------------------- sizes
#: The largest ``--config`` file read: settings are a few KiB, so a bigger file is a mistake.
MAX_CONFIG_BYTES = 1 << 20


def replay_size(config: RunConfig) -> int:
    """Transitions the run's replay holds: ``replay_capacity``, but no more than the run can
    fill (its steps, plus room for a resume to a longer budget)."""
    return min(config.replay_capacity, config.schedule.total_steps + 10_000)


def check_batch_sizes(config: RunConfig, rewarder_batch: int | None) -> None:
    """Refuse a batch the replay can never fill: the learning step waits for one, so the run
    would end without a single update. ``rewarder_batch``: the rewarder's batch in effect."""
    size = replay_size(config)
    rewarder = (
        "rewarder.batch_size" if config.rewarder.batch_size is not None else "the rewarder's batch"
    )
    for name, batch in (("sac.batch_size", config.sac.batch_size), (rewarder, rewarder_batch)):
        if isinstance(batch, int) and batch > size:
            raise ConfigError(
                f"{name} = {batch:,} is larger than the replay buffer ({size:,} transitions: "
                f"min(replay_capacity {config.replay_capacity:,}, schedule.total_steps "
                f"{config.schedule.total_steps:,} + 10 000)), so no update would ever run; "
                f"expected ≤ {size:,}"
            )
