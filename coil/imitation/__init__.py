"""Imitation rewarders behind one interface: GAIL (AIRL reward), SAIL and PWIL.

``make_rewarder(name, feat_dim, **kw)`` builds one by name; see :mod:`coil.imitation.base` for
the interface and the training-loop contract, :mod:`coil.imitation.pwil` for the episode-stateful
PWIL contract, and :mod:`coil.imitation.cache` for caching pre-trained SAIL models.
"""

import importlib
import pkgutil

from coil.imitation.base import (
    REWARDERS,
    FeatureNormalizer,
    PretrainContext,
    Rewarder,
    RewarderConfig,
    RewarderContext,
    make_rewarder,
    rewarder_names,
)
from coil.imitation.cache import array_hash, cache_key, load_or_train, pretrain_key_parts
from coil.imitation.gail import GAIL, GAILConfig
from coil.imitation.inverse_dynamics import InverseDynamics
from coil.imitation.penalty import gradient_penalty
from coil.imitation.pwil import PWIL, PWILConfig
from coil.imitation.sail import SAIL, SAILConfig, policy_prior_loss
from coil.imitation.vae import NextStateVAE, pretrain_vae

# Every module of this package, so a rewarder in a new file (a subclass that sets ``name``) is
# known without an edit here.
for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = [
    "GAIL",
    "REWARDERS",
    "PWIL",
    "SAIL",
    "FeatureNormalizer",
    "GAILConfig",
    "InverseDynamics",
    "NextStateVAE",
    "PretrainContext",
    "PWILConfig",
    "Rewarder",
    "RewarderConfig",
    "RewarderContext",
    "SAILConfig",
    "array_hash",
    "cache_key",
    "gradient_penalty",
    "load_or_train",
    "make_rewarder",
    "policy_prior_loss",
    "pretrain_key_parts",
    "pretrain_vae",
    "rewarder_names",
]
