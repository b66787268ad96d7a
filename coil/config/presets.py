"""Named run configurations, for the CLI and for Python programs alike.

:func:`demo_config` is ``coil demo``'s run (the CLI imports it from here, so a script can start
from the very settings the demo uses: ``coil.demo_config(steps=...)``).
"""

from __future__ import annotations

from coil.config.schema import RunConfig


def demo_config(steps: int | None = None, method: str = "coil", seed: int = 0) -> RunConfig:
    """A short but real co-imitation on cheetah-2to3 sized for ~10 minutes on 2 cores.

    Smaller than the paper's in every budget (stated here, saved in config.json): 12 episodes of
    1000 steps, 2 episodes per morphology (4 random warm-up bodies, then 2 from BO), batch 256,
    2 × 128 networks, SAIL prior pre-trained on 5 000 random steps, 2 evaluation episodes.
    """
    overrides: dict = {
        "task": "cheetah-2to3",
        "method": method,
        "seed": seed,
        "schedule.total_steps": steps or 12_000,
        "schedule.episodes_per_morphology": 2,
        "schedule.random_action_steps": 2_000,
        "schedule.rewarder_warmup_steps": 3_000,
        "schedule.morphology_warmup_steps": 8_000,
        "schedule.eval_every_episodes": 8,
        "schedule.eval_episodes": 2,
        "schedule.checkpoint_every_episodes": 4,
        "sac.batch_size": 256,
        "sac.hidden_sizes": (128, 128),
        "rewarder.batch_size": 256,
        "prior.pretrain_steps": 5_000,
        "prior.vae_epochs": 30,
        "prior.inverse_epochs": 10,
        # BO's acquisition search, smaller (read only by methods whose optimiser is BO)
        "bo.num_restarts": 4,
        "bo.raw_samples": 128,
    }
    return RunConfig().with_overrides(overrides)
