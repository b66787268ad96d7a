"""Each component's section of the run config: its own options, declared, defaults its own.

A rewarder's section holds the fields of its config dataclass other than the options every
rewarder shares (``rewarder.*``) and the prior's (``prior.vae_scaler``); an optimiser's holds its
constructor's keyword options other than the ones the run supplies (space, seed, device) and
those no JSON file can spell (a Q-function, a dtype). Names and types are declared here, so an
editor sees ``config.bo.window``; every default is read from the component (:func:`defaults`),
so a default is changed in one place, and the options' help is the component's docstring
(found through :data:`coil.imitation.REWARDERS` and :data:`coil.morpho.OPTIMIZERS`).
``tests/test_config.py`` checks that the sections cover those registries option for option: a
new component, or a new option of one, needs its line here.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass
from typing import Any

from coil.imitation import REWARDERS
from coil.morpho import OPTIMIZERS


def defaults(component: type) -> dict[str, Any]:
    """Each option's default: a config dataclass's fields, else its constructor's arguments."""
    if dataclasses.is_dataclass(component):
        return {f.name: f.default for f in dataclasses.fields(component)}
    parameters = inspect.signature(component).parameters.values()
    return {p.name: p.default for p in parameters if p.default is not p.empty}


_GAIL, _PWIL, _SAIL = (defaults(REWARDERS[name].config_cls) for name in ("gail", "pwil", "sail"))
_BO, _CMAES, _HILLCLIMB, _QFUNCTION = (
    defaults(OPTIMIZERS[name]) for name in ("bo", "cmaes", "hillclimb", "qfunction")
)


@dataclass(frozen=True)
class BOSection:
    """The ``bo`` optimiser's options: the keyword arguments of
    :class:`coil.morpho.BayesianOptimizer`, described in its docstring (the run supplies the
    morphology space and the seed)."""

    beta: float = _BO["beta"]
    window: int = _BO["window"]
    num_restarts: int = _BO["num_restarts"]
    raw_samples: int = _BO["raw_samples"]
    maxiter: int = _BO["maxiter"]
    fit_maxiter: int | None = _BO["fit_maxiter"]
    recommend: str = _BO["recommend"]
    auto_threshold: int | None = _BO["auto_threshold"]
    gp: str = _BO["gp"]


@dataclass(frozen=True)
class CMAESSection:
    """The ``cmaes`` optimiser's options (:class:`coil.morpho.CMAES`)."""

    popsize: int = _CMAES["popsize"]
    sigma0: float = _CMAES["sigma0"]
    recommend: str = _CMAES["recommend"]


@dataclass(frozen=True)
class HillClimbSection:
    """The ``hillclimb`` optimiser's options (:class:`coil.morpho.HillClimb`)."""

    step: float = _HILLCLIMB["step"]


@dataclass(frozen=True)
class QFunctionSection:
    """The ``qfunction`` optimiser's options (:class:`coil.morpho.QFunctionOptimizer`; the
    run supplies its critic and device)."""

    n_particles: int = _QFUNCTION["n_particles"]
    n_iters: int = _QFUNCTION["n_iters"]
    epsilon_steps: int = _QFUNCTION["epsilon_steps"]


@dataclass(frozen=True)
class GAILSection:
    """GAIL's own options: :class:`coil.imitation.GAILConfig` less the shared ``rewarder.*``
    ones (its own batch, 64, is used unless ``rewarder.batch_size`` is set)."""

    hidden: tuple[int, ...] = _GAIL["hidden"]
    dropout: float = _GAIL["dropout"]
    lr: float = _GAIL["lr"]
    weight_decay: float = _GAIL["weight_decay"]
    expert_label: float = _GAIL["expert_label"]
    agent_label: float = _GAIL["agent_label"]
    grad_penalty: float = _GAIL["grad_penalty"]
    grad_penalty_target: float = _GAIL["grad_penalty_target"]


@dataclass(frozen=True)
class SAILSection:
    """SAIL's own options (:class:`coil.imitation.SAILConfig`; its ``vae_scaler`` is
    ``prior.vae_scaler``, the prior's weight)."""

    hidden: tuple[int, ...] = _SAIL["hidden"]
    lr: float = _SAIL["lr"]
    betas: tuple[float, float] = _SAIL["betas"]
    weight_decay: float = _SAIL["weight_decay"]
    gp_weight: float = _SAIL["gp_weight"]
    reward_standardize: str = _SAIL["reward_standardize"]
    demo_ref_size: int = _SAIL["demo_ref_size"]
    vae_latent: int = _SAIL["vae_latent"]
    vae_hidden: tuple[int, ...] = _SAIL["vae_hidden"]
    vae_beta: float = _SAIL["vae_beta"]
    vae_lr: float = _SAIL["vae_lr"]
    online_inverse_dynamics: bool = _SAIL["online_inverse_dynamics"]
    inv_hidden: tuple[int, ...] = _SAIL["inv_hidden"]
    inv_lr: float = _SAIL["inv_lr"]
    inv_betas: tuple[float, float] = _SAIL["inv_betas"]
    inv_weight_decay: float = _SAIL["inv_weight_decay"]
    prior_reduction: str = _SAIL["prior_reduction"]


@dataclass(frozen=True)
class PWILSection:
    """PWIL's own options (:class:`coil.imitation.PWILConfig`).

    Its ``normalize_features`` is the shared ``rewarder.normalize_features``: off unless set
    there, though a PWILConfig made on its own has it on.
    """

    alpha: float = _PWIL["alpha"]
    beta: float = _PWIL["beta"]
    episode_length: int = _PWIL["episode_length"]
    subsample: int = _PWIL["subsample"]
    stored_reward_key: str = _PWIL["stored_reward_key"]


#: Rewarder name (in :data:`coil.imitation.REWARDERS`) → its section.
REWARDER_SECTIONS: dict[str, type] = {"gail": GAILSection, "pwil": PWILSection, "sail": SAILSection}
#: Optimiser name (in :data:`coil.morpho.OPTIMIZERS`) → its section; ``random`` and ``fixed``
#: have no options.
OPTIMIZER_SECTIONS: dict[str, type] = {
    "bo": BOSection,
    "cmaes": CMAESSection,
    "hillclimb": HillClimbSection,
    "qfunction": QFunctionSection,
}
