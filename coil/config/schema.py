"""The run config: one frozen dataclass tree, defaults from the paper's appendix.

::

    {"task": "cheetah-2to3", "method": "coil", "seed": 0, "device": "cpu", "threads": 1,
     "replay_capacity": 1500000, "compile": "auto", "morphology": null,
     "schedule": {...},   # ScheduleConfig: when each phase of Algorithm 1 starts
     "sac": {...},        # coil.rl.sac.SACConfig
     "rewarder": {...},   # RewarderSettings: options every rewarder shares
     "prior": {...}, "metric": {...}, "probe": {...},
     "sail": {...}, "bo": {...}}   # the method's rewarder's and optimiser's own options

Every component's section is a field (``config.gail.dropout`` exists whatever the method, so a
sweep's ``--set bo.window=30`` suits all its methods), but only the selected method's reach the
run (:meth:`RunConfig.rewarder_options`, :meth:`RunConfig.optimizer_options`) and its
``config.json`` (:meth:`RunConfig.to_dict`). A config is changed by making a new one
(:meth:`RunConfig.with_overrides`, :meth:`RunConfig.replace`), never in place.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from coil.config import device
from coil.config.components import (
    OPTIMIZER_SECTIONS,
    REWARDER_SECTIONS,
    BOSection,
    CMAESSection,
    GAILSection,
    HillClimbSection,
    PWILSection,
    QFunctionSection,
    SAILSection,
)
from coil.config.files import read_config_file
from coil.config.keys import flatten, nest, settings
from coil.config.migrate import migrate
from coil.config.parse import parse_settings
from coil.config.validate import (
    INF,
    LAYERS,
    SEED,
    THREADS,
    at_least,
    check_batch_fits,
    check_pinned_body,
    check_probes,
    check_rewarder_options,
    check_rules,
    check_task_and_method,
    number_in,
    one_of,
    setting,
)
from coil.errors import ConfigError
from coil.imitation import REWARDERS
from coil.io import write_bytes_atomic
from coil.morpho import OPTIMIZERS
from coil.rl.sac import SACConfig
from coil.tasks import METHODS, get_method


@dataclass(frozen=True)
class ScheduleConfig:
    """When each part of Algorithm 1 starts (environment steps) and how often things happen.

    Defaults are the authors' schedule: random actions for the first 10 000 steps, rewarder-only
    warm-up until 20 000 steps, then SAC updates; morphologies drawn uniformly from the bounds
    for the first 60 000 steps, then the optimiser takes over.
    """

    total_steps: int = setting(
        1_500_000, at_least(1), "environment steps of the whole run (paper: 1.5 M)."
    )
    episodes_per_morphology: int = setting(  # N_ξ in the paper
        20, at_least(1), "episodes each morphology is trained for (N_ξ)."
    )
    random_action_steps: int = setting(
        10_000, at_least(0), "steps of uniformly random actions at the start."
    )
    rewarder_warmup_steps: int = setting(
        20_000,
        at_least(0),
        "steps until SAC starts updating (only the rewarder trains before).",
    )
    morphology_warmup_steps: int = setting(
        60_000, at_least(0), "steps of uniformly drawn morphologies before the optimiser."
    )
    eval_every_episodes: int = setting(20, at_least(1), "episodes between two evaluations.")
    eval_episodes: int = setting(10, at_least(1), "deterministic episodes per evaluation.")
    checkpoint_every_episodes: int = setting(20, at_least(1), "episodes between two checkpoints.")
    max_episode_steps: int | None = setting(
        None,
        at_least(1, optional=True),
        "episode length cap; none = the task's (1000 cheetah, 300 humanoid).",
    )


@dataclass(frozen=True)
class RewarderSettings:
    """Rewarder options shared by GAIL, SAIL and PWIL (each one's own are in its section)."""

    batch_size: int | None = setting(
        None,
        at_least(1, optional=True),
        "batch of each rewarder update; none keeps the rewarder's own (SAIL, PWIL 1024; GAIL 64).",
    )
    updates_per_step: int = setting(
        1,
        at_least(1),
        "rewarder updates per environment step, each on a fresh imitator batch after the first.",
    )
    use_transitions: bool = setting(
        False, help="score (φ(s), φ(s')) instead of φ(s') alone (paper: false)."
    )
    normalize_features: bool = setting(
        False, help="standardise the rewarder's inputs with the demonstrations' mean/std."
    )
    reward_scale: float = setting(
        1.0, number_in(-INF, INF), "a constant multiplier applied to every reward."
    )


@dataclass(frozen=True)
class PriorSettings:
    """SAIL's policy prior: pre-training budget and weight (the authors' settings).

    ``pretrain_steps`` random-action steps (random bodies when co-adapting) train ``g_inv`` for
    ``inverse_epochs``; then the policy's mean is pulled toward the prior's actions on those
    states for ``policy_epochs`` at ``policy_batch_size``. In the loop, ``g_inv`` takes
    ``inverse_updates_per_step`` steps on the imitator's replay batch per environment step.
    """

    vae_scaler: float = setting(
        1.0,
        number_in(0.0, INF),
        "weight of the prior's term in the policy loss (SAIL's ``vae_scaler``).",
    )
    pretrain_steps: int = setting(
        50_000, at_least(0), "random-action steps collected to pre-train the prior."
    )
    vae_epochs: int = setting(
        100, at_least(0), "epochs of the next-state VAE on the demonstrations."
    )
    inverse_epochs: int = setting(
        300, at_least(0), "epochs of the inverse-dynamics model g_inv on the pre-training steps."
    )
    policy_epochs: int = setting(
        300, at_least(0), "epochs pulling the policy's mean toward the prior's actions."
    )
    policy_batch_size: int = setting(1024, at_least(1), "batch of those policy epochs.")
    inverse_updates_per_step: int = setting(
        1, at_least(1), "g_inv updates per environment step in the loop."
    )


@dataclass(frozen=True)
class MetricSettings:
    """How distances are measured: ground cost and the position features' flavour."""

    ground: str = setting(
        "euclidean",
        one_of("euclidean", "sqeuclidean"),
        "ground cost of W: euclidean (W1, the paper's definition) or sqeuclidean (W2², the "
        "authors' code).",
    )
    positions: str = setting(
        "norm", one_of("norm", "rel", "abs"), "position features: norm, rel or abs."
    )
    velocities: str = setting(
        "rel", one_of("rel", "abs", optional=True), "velocity features: rel, abs or none."
    )
    frame: str = setting(
        "world",
        one_of("world", "heading"),
        "frame of the features: world (x, y, z) or heading (the root's yaw frame: a robot that "
        "turns is compared on its gait, not its heading; demonstrations recorded with --frame "
        "heading).",
    )


@dataclass(frozen=True)
class ProbeSettings:
    """Probe episodes: between training blocks, the optimiser names candidate bodies
    and the current policy runs deterministic episodes on each, with no learning and nothing
    stored; their distances join the optimiser's history as probe observations, and the next
    training body is chosen from that enlarged history. Off unless the method turns them on
    (``coil-probe``: 4 bodies) or ``probe.bodies`` is set: the evidence run is pending."""

    bodies: int | None = setting(
        None,
        at_least(0, optional=True),
        "candidate bodies probed after a block the optimiser follows (0: no probes); none takes "
        "the method's (coil-probe 4, every other method 0).",
    )
    episodes: int = setting(
        1,
        at_least(1),
        "deterministic episodes of the current policy on each candidate (their mean distance is "
        "the probe's y).",
    )
    every: int = setting(
        1, at_least(1), "optimiser blocks between two probe rounds (1: after every block)."
    )


@dataclass(frozen=True)
class CommitSettings:
    """When a body search stops searching and trains only on the body it recommends.

    A search keeps moving the policy across bodies, and a policy that keeps meeting new bodies
    learns none of them as well as one body trained throughout; committing turns the rest of
    the budget into training on one body. The commit happens at the first block end in the
    optimiser's phase where any rule that is set holds; the body is the optimiser's
    recommendation then (what the run would report), kept to the end. Off unless set.
    """

    step: int | None = setting(
        None, at_least(0, optional=True), "commit at the first block end from this step on."
    )
    fraction: float | None = setting(
        None,
        number_in(0.0, 1.0, optional=True),
        "commit from this fraction of schedule.total_steps on (the first of step and fraction).",
    )
    spread: float | None = setting(
        None,
        number_in(0.0, 1.0, low_open=True, optional=True),
        "commit once the optimiser's search distribution is narrower than this (its largest "
        "standard deviation in the unit box; population optimisers only, e.g. cmaes).",
    )

    @property
    def enabled(self) -> bool:
        return self.step is not None or self.fraction is not None or self.spread is not None

    def step_due(self, steps: int, total_steps: int) -> bool:
        """Whether the step rule (``step`` or ``fraction``) holds at ``steps``."""
        if self.step is not None and steps >= self.step:
            return True
        return self.fraction is not None and steps >= self.fraction * total_steps


#: Rules of SAC's hyper-parameters (``coil.rl.sac.SACConfig`` is the agent's, declared there).
SAC_RULES = {
    "batch_size": at_least(1),
    "gamma": number_in(0.0, 1.0),
    "lr": number_in(0.0, INF, low_open=True),
    "tau": number_in(0.0, 1.0, low_open=True),
    "critic_weight_decay": number_in(0.0, INF),
    "updates_per_step": at_least(1),
    "target_entropy": number_in(-INF, INF, optional=True),
    "init_alpha": number_in(0.0, INF, low_open=True),
    "n_critics": at_least(1),
    "hidden_sizes": LAYERS,
    "hidden_dtype": one_of("float32", "bfloat16"),
    "seed": SEED,
    "num_threads": THREADS,
}


def _section(cls: type, **metadata: Any) -> Any:
    return field(default_factory=cls, metadata=metadata)


def _component(name: str) -> Any:
    """The field of component ``name``'s section; its options' help is the component's."""
    if name in REWARDER_SECTIONS:
        return _section(REWARDER_SECTIONS[name], docs=REWARDERS[name].config_cls)
    return _section(OPTIMIZER_SECTIONS[name], docs=OPTIMIZERS[name])


@dataclass(frozen=True)
class RunConfig:
    """One run of Algorithm 1: a method on a task, and every setting it uses."""

    task: str = setting(
        "cheetah-2to3",
        help="the task (coil train --task), or MJCF::BODY.toml for a robot given by files.",
    )
    method: str = setting(
        "coil", help="the method: a rewarder and a morphology optimiser (coil train --method)."
    )
    seed: int = setting(0, SEED, "random seed of the run (environments, networks, optimiser).")
    device: str = setting("cpu", help="torch device: cpu, cuda or cuda:N, mps.")
    # Small networks run fastest on one thread, and many threads spinning for a busy core slow
    # every update tens of times; raise it only on an idle many-core host.
    threads: int | None = setting(
        1,
        THREADS,
        "torch threads on CPU (1 is fastest for small networks; none = torch's default).",
    )
    replay_capacity: int = setting(1_500_000, at_least(1), "transitions the replay buffer holds.")
    # "off" runs the eager reference path (bit-identical to earlier coil); "on" compiles it with
    # torch.compile; "auto" compiles runs long enough to win back the compile time where the
    # step covers the method (coil/train/compiled_step.py).
    compile: str = setting(
        "auto",
        one_of("auto", "on", "off"),
        "the learning step: off (eager reference path), on (torch.compile) or auto.",
    )
    morphology: str | None = setting(
        None,
        help="pinned body of a method without adaptation, NAME=VALUE,... (others at the "
        "default); none: the robot's default body.",
    )
    schedule: ScheduleConfig = _section(ScheduleConfig)
    sac: SACConfig = _section(SACConfig, rules=SAC_RULES)
    rewarder: RewarderSettings = _section(RewarderSettings)
    prior: PriorSettings = _section(PriorSettings)
    metric: MetricSettings = _section(MetricSettings)
    probe: ProbeSettings = _section(ProbeSettings)
    commit: CommitSettings = _section(CommitSettings)
    # each component's own options (components.py); the method's are the ones in use
    gail: GAILSection = _component("gail")
    pwil: PWILSection = _component("pwil")
    sail: SAILSection = _component("sail")
    bo: BOSection = _component("bo")
    cmaes: CMAESSection = _component("cmaes")
    hillclimb: HillClimbSection = _component("hillclimb")
    qfunction: QFunctionSection = _component("qfunction")

    # -- what the run reads -------------------------------------------------------------------
    def rewarder_options(self) -> dict[str, Any]:
        """Keyword arguments for the selected method's rewarder
        (``make_rewarder(get_method(method).rewarder, feat_dim, **kw)``).

        The shared ``rewarder.*`` options (``batch_size`` only when set: None keeps the
        rewarder's own default, GAIL 64) and the rewarder's own section. Seed- and device-free:
        the loop adds ``seed=``, ``device=`` and SAIL's ``act_dim``, ``xi_dim`` and
        ``vae_scaler`` (``prior.vae_scaler``). A new dict each call.
        """
        r = self.rewarder
        kw: dict[str, Any] = {
            "use_transitions": r.use_transitions,
            "normalize_features": r.normalize_features,
            "reward_scale": r.reward_scale,
        }
        name = get_method(self.method).rewarder
        if name in REWARDER_SECTIONS:
            kw.update(dataclasses.asdict(getattr(self, name)))
        if r.batch_size is not None:
            kw["batch_size"] = r.batch_size
        return kw

    def optimizer_options(self) -> dict[str, Any]:
        """Keyword arguments for the selected method's morphology optimiser constructor
        (``make_optimizer(get_method(method).optimizer, space, seed=seed, **kw)``); seed-free,
        the loop adds ``seed=`` (and ``device=`` for ``qfunction``). A new dict each call."""
        name = get_method(self.method).optimizer
        return dataclasses.asdict(getattr(self, name)) if name in OPTIMIZER_SECTIONS else {}

    def probe_bodies(self) -> int:
        """Bodies probed per round: ``probe.bodies``, or the method's own when that is none."""
        if self.probe.bodies is not None:
            return self.probe.bodies
        return get_method(self.method).probe_bodies

    # -- new configs from this one --------------------------------------------------------------
    def with_overrides(self, overrides: dict[str, Any]) -> RunConfig:
        """A new config with dotted keys set (``{"sac.batch_size": 256, "bo.window": "30"}``).

        String values are parsed as on the command line (``"true"``, ``"none"``, ``"64,64"``,
        ``"1e5"``); other values are taken as they are. Old keys (``optimizer.<name>``,
        ``rewarder.extra.<name>``) go to the selected method's sections. An unknown key lists
        the valid ones; a value of the wrong type or against its field's rule is refused.
        Switching to a method with settings of its own (:attr:`coil.tasks.Method.settings`)
        applies those first; the ones given here win. This config is left unchanged.
        """
        method = overrides.get("method", self.method)
        method = method if isinstance(method, str) else ""
        if method != self.method and method in METHODS:  # a method's own settings, then these
            overrides = {**METHODS[method].settings, **overrides}
        flat = flatten(migrate(nest(overrides), method, settings(RunConfig)))
        config = parse_settings(self, flat)
        check_rules(config, flat)
        return config

    def replace(self, **changes: Any) -> RunConfig:
        """``dataclasses.replace`` of the top-level fields (``config.replace(seed=3)``)."""
        return dataclasses.replace(self, **changes)

    # -- files ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The config as ``config.json`` holds it: every setting, and of the components'
        sections the selected method's rewarder's and optimiser's only."""
        method = get_method(self.method)
        unused = (REWARDER_SECTIONS.keys() | OPTIMIZER_SECTIONS.keys()) - {
            method.rewarder,
            method.optimizer,
        }
        d = {k: v for k, v in dataclasses.asdict(self).items() if k not in unused}
        d["sac"] = self.sac.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str | None = None) -> RunConfig:
        """A config from a (nested) dict, old format and every component's section included;
        ``where`` (a file name) prefixes any error."""
        if not isinstance(d, dict):
            raise ConfigError(
                f"{where or 'configuration'}: expected a JSON object of settings, "
                f"got {type(d).__name__}"
            )
        d = {k: v for k, v in d.items() if k != "run"}  # a run's identity, not a setting
        try:
            return cls().with_overrides(flatten(d))
        except ValueError as exc:
            if where is None:
                raise
            raise ConfigError(f"{where}: {exc}") from None

    def save(self, path: str | Path) -> None:
        """Write ``path`` atomically (a temporary file, then a rename)."""
        write_bytes_atomic(path, json.dumps(self.to_dict(), indent=2).encode())

    @classmethod
    def load(cls, path: str | Path) -> RunConfig:
        return cls.from_dict(read_config_file(path), where=str(path))

    def validate(self, check_device: bool = True) -> RunConfig:
        """Check every setting against its rule, the task, the method, the rewarder's options,
        the batches against the replay and (``check_device``) that the device exists here;
        returns ``self``."""
        method = check_task_and_method(self.task, self.method)
        check_rules(self)
        rewarder_batch = check_rewarder_options(method.rewarder, self.rewarder_options())
        replay = replay_size(self)
        why = (
            f"min(replay_capacity {self.replay_capacity:,}, schedule.total_steps "
            f"{self.schedule.total_steps:,} + 10 000)"
        )
        check_batch_fits("sac.batch_size", self.sac.batch_size, replay, why)
        named = "rewarder.batch_size" if self.rewarder.batch_size is not None else None
        check_batch_fits(named or "the rewarder's batch", rewarder_batch, replay, why)
        check_pinned_body(self.morphology, method, self.task)
        check_probes(self.probe_bodies(), method)
        if check_device:
            device.check_device(self.device)
        elif not isinstance(self.device, str) or not self.device:
            raise ConfigError(f"device = {self.device!r} is not a device name")
        return self


def replay_size(config: RunConfig) -> int:
    """Transitions the run's replay holds: ``replay_capacity``, but no more than the run can
    fill (its steps, plus room for a resume to a longer budget)."""
    return min(config.replay_capacity, config.schedule.total_steps + 10_000)


def run_threads(config: RunConfig) -> int | None:
    """The torch threads a run's settings ask for: ``sac.num_threads`` where set, else
    ``threads`` on CPU; None leaves torch's default."""
    if config.sac.num_threads is not None:
        return config.sac.num_threads
    return config.threads if config.threads and config.device == "cpu" else None
