"""Issue 5, "Learning": on a small task every rewarder moves the imitator toward the demonstrator.

Task: a 2-D point mass. An action a ∈ [−1, 1]² moves the position p ∈ R² by ``STEP · a``;
episodes start near the origin (seeded noise) and last ``HORIZON`` steps, with no termination.
The features are φ(s) = p. The policy also sees the elapsed fraction t / T of the episode: PWIL's
reward depends on the episode so far (which demonstration atoms are used up), and without the time
a policy that cannot tell the first step from the twentieth settles, on some seeds, at the start
(where the first step is well rewarded; e.g. seed 0: W₁ 0.98 → 1.15). The demonstrator is a
scripted controller that walks to the goal (1, 1) and hovers there with small noise.

For each rewarder, SAC is trained by the real loop's learning step, ``CoImitation.learn_step``,
called once per environment step on this task's agent, rewarder and replay (one rewarder update
on a demonstration batch vs the sampled imitator batch, then SAC updates with the batch's rewards
recomputed by the updated rewarder; PWIL: per-step rewards stored at collection time in
``step_reward``; SAIL: VAE pre-trained on the demonstrations, inverse dynamics on random-action
transitions, the policy prior in the actor loss and online inverse-dynamics steps). Only the
environment interaction is this file's: the point mass is not a MuJoCo body. The measured
quantity is the exact W₁ distance between the positions the deterministic policy visits in
``N_EVAL`` evaluation episodes and all demonstration positions, before and after training.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from coil.config import RunConfig
from coil.imitation import Rewarder, make_rewarder
from coil.metrics.wasserstein import wasserstein
from coil.rl.replay import ReplayBuffer
from coil.rl.sac import SAC, SACConfig
from coil.tasks import get_method
from coil.train.loop import CoImitation, LoopState

torch.set_num_threads(1)

# ----- the task -----------------------------------------------------------------------------
DIM = 2  # position, action and feature dimension
OBS_DIM = DIM + 1  # [p, t / HORIZON]
STEP = 0.1
HORIZON = 40
START_NOISE = 0.05
GOAL = np.array([1.0, 1.0])
N_DEMOS = 8
N_EVAL = 3

# ----- the training budget ------------------------------------------------------------------
TRAIN_STEPS = 2_000  # 50 episodes, one SAC (and rewarder) update per step
RANDOM_STEPS = 400  # uniform random actions first, as the real loop's schedule
BATCH = 128
SAIL_PRETRAIN_STEPS = 400  # random-action transitions for g_inv

SMALL = (64, 64)
# init_alpha 0.1: the imitation rewards are O(1), and from α = 1 the temperature takes ~1 000
# updates to come down (α ≈ 0.4), the entropy bonus outweighing the reward meanwhile; e.g. GAIL,
# seed 0, 2 000 steps, from α = 1 (and without t / T): still overshooting the goal, ratio 0.46.
SAC_KW: dict[str, Any] = {
    "batch_size": BATCH,
    "gamma": 0.9,
    "hidden_sizes": SMALL,
    "lr": 1e-3,
    "init_alpha": 0.1,
}
REWARDER_KW: dict[str, dict[str, Any]] = {
    "gail": {"hidden": SMALL, "batch_size": BATCH},
    "sail": {
        "hidden": SMALL,
        "batch_size": BATCH,
        "vae_latent": 8,
        "vae_hidden": (32, 32),
        "inv_hidden": SMALL,
        "act_dim": DIM,
    },
    # Raw positions, not demonstration-standardised ones: the demonstrations sit mostly at the
    # goal, so their std is ≈ 0.26 and the standardised reward exp(−β·d/(σ·√2)) falls to 1/e
    # within ≈ 0.07 of the unused atoms; a policy that overshoots the goal then has no signal
    # back (seeds 0, 1, 2: W₁ ratio 0.66, 0.21, 0.04 after the same budget). On one 2-D position
    # the standardisation has no scales to reconcile, so switching it off loses nothing here.
    "pwil": {"episode_length": HORIZON, "normalize_features": False},
}

# The margin: training must cut the initial W₁ to below a third. Measured through the loop's
# _learn (before → after, seed 0; demonstration half vs half: 0.038):
#   TRAIN_STEPS = 2 000:  gail 1.214 → 0.057 (0.05)  sail 1.214 → 0.175 (0.14)  pwil → 0.083 (0.07)
#   TRAIN_STEPS = 3 000:  gail 1.214 → 0.056 (0.05)  sail 1.214 → 0.056 (0.05)  pwil → 0.050 (0.04)
# (the test's own per-step loop before it called _learn, 3 000 steps, seeds 0 / 1 / 2: ratios
# ≤ 0.05, ≤ 0.15, ≤ 0.18). With the reward's sign flipped in _learn, GAIL: 1.214 → 2.342.
MARGIN = 1.0 / 3.0
SEED = 0


class PointMass:
    """``p' = p + STEP · clip(a, −1, 1)``; starts at ``START_NOISE · N(0, I)``."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.p = np.zeros(DIM)
        self.t = 0

    @property
    def position(self) -> np.ndarray:
        return self.p.copy()

    def obs(self) -> np.ndarray:
        return np.append(self.p, self.t / HORIZON)

    def reset(self) -> np.ndarray:
        self.p = START_NOISE * self.rng.standard_normal(DIM)
        self.t = 0
        return self.obs()

    def step(self, action: np.ndarray) -> np.ndarray:
        self.p = self.p + STEP * np.clip(action, -1.0, 1.0)
        self.t += 1
        return self.obs()


def demonstrator_action(p: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Head for the goal at full speed, then hover around it (proportional control + noise)."""
    a = np.clip(5.0 * (GOAL - p), -1.0, 1.0) + 0.3 * rng.standard_normal(DIM)
    return np.clip(a, -1.0, 1.0)


def demonstrations(seed: int = 12_345) -> list[np.ndarray]:
    """``N_DEMOS`` episodes of positions, each ``(HORIZON + 1, DIM)``."""
    env, rng = PointMass(seed), np.random.default_rng(seed + 1)
    episodes = []
    for _ in range(N_DEMOS):
        env.reset()
        ep = [env.position]
        for _ in range(HORIZON):
            env.step(demonstrator_action(env.position, rng))
            ep.append(env.position)
        episodes.append(np.asarray(ep))
    return episodes


def evaluation_positions(agent: SAC) -> np.ndarray:
    """Positions visited by the deterministic policy in ``N_EVAL`` episodes (fixed starts)."""
    env = PointMass(seed=777)
    visited = []
    for _ in range(N_EVAL):
        obs = env.reset()
        visited.append(env.position)
        for _ in range(HORIZON):
            obs = env.step(agent.act(obs, deterministic=True))
            visited.append(env.position)
    return np.asarray(visited)


# ----- the loop -----------------------------------------------------------------------------
def build_rewarder(
    name: str, seed: int, demo_feat: torch.Tensor, demo_next: torch.Tensor
) -> Rewarder:
    rewarder = make_rewarder(name, DIM, seed=seed, **REWARDER_KW[name])
    rewarder.set_demonstrations(demo_feat, demo_next)
    if name == "sail":
        rewarder.pretrain_vae((demo_feat, demo_next), epochs=100, batch=64, seed=seed)
        env, rng = PointMass(seed + 1), np.random.default_rng(seed + 2)
        feats, nexts, actions = [], [], []
        while len(actions) < SAIL_PRETRAIN_STEPS:
            env.reset()
            for _ in range(HORIZON):
                a = rng.uniform(-1.0, 1.0, DIM)
                feats.append(env.position)
                env.step(a)
                nexts.append(env.position)
                actions.append(a)
        f, n, a = (np.asarray(v, dtype=np.float32) for v in (feats, nexts, actions))
        rewarder.pretrain_inverse_dynamics(f, n, None, a, epochs=30, batch=64, seed=seed)
    return rewarder


def loop_config(rewarder: Rewarder) -> RunConfig:
    """The settings ``learn_step`` reads, as a real run's configuration: one update of each kind per
    step, SAC from the first full batch on."""
    return RunConfig(task="cheetah-2to3", method="sail").with_overrides(
        {
            "sac.batch_size": BATCH,
            "rewarder.batch_size": rewarder.config.batch_size,
            "rewarder.updates_per_step": 1,
            "prior.inverse_updates_per_step": 1,
            "sac.updates_per_step": 1,
            "schedule.rewarder_warmup_steps": 0,
        },
    )


class Loop:
    """What ``CoImitation.learn_step`` uses of its run, for this task's agent, rewarder and
    replay: the method itself is the loop's (``learn = CoImitation.learn_step``). When it
    starts reading another attribute of its run, this fails with an AttributeError naming it:
    add it here as ``CoImitation.__init__`` sets it."""

    learn = CoImitation.learn_step
    _learning_phase = CoImitation._learning_phase
    _rewarder_updates = CoImitation._rewarder_updates
    _sac_updates = CoImitation._sac_updates
    _keep_losses = CoImitation._keep_losses

    def __init__(self, agent: SAC, rewarder: Rewarder, replay: ReplayBuffer, demo_feat, demo_next):
        self.config = loop_config(rewarder)
        self.method = get_method(self.config.method)
        self.state = LoopState()
        self.agent, self.rewarder, self.replay = agent, rewarder, replay
        self.demo_feat, self.demo_next = demo_feat, demo_next
        self._last_losses: dict[str, float] = {}
        self._step = None  # no compiled learning step: the eager path


def imitate(name: str, seed: int, steps: int = TRAIN_STEPS) -> tuple[float, float, float]:
    """Train SAC + ``name`` for ``steps`` environment steps.

    Returns ``(W₁ before, W₁ after, W₁ between two halves of the demonstrations)``.
    """
    torch.manual_seed(seed)  # GAIL's dropout draws from the global generator
    demos = demonstrations()
    demo_positions = np.concatenate(demos)
    demo_feat = torch.as_tensor(np.concatenate([e[:-1] for e in demos]), dtype=torch.float32)
    demo_next = torch.as_tensor(np.concatenate([e[1:] for e in demos]), dtype=torch.float32)
    reference = wasserstein(np.concatenate(demos[::2]), np.concatenate(demos[1::2]))

    agent = SAC(OBS_DIM, DIM, 0, SACConfig(**SAC_KW, seed=seed))
    replay = ReplayBuffer(steps, OBS_DIM, DIM, 0, DIM, seed=seed)
    rewarder = build_rewarder(name, seed, demo_feat, demo_next)
    loop = Loop(agent, rewarder, replay, demo_feat, demo_next)
    rng = np.random.default_rng(seed)
    env = PointMass(seed + 3)

    before = wasserstein(evaluation_positions(agent), demo_positions)
    done_steps = 0
    while done_steps < steps:
        obs = env.reset()
        rewarder.start_episode()
        for _ in range(HORIZON):
            a = rng.uniform(-1.0, 1.0, DIM) if done_steps < RANDOM_STEPS else agent.act(obs)
            feat = env.position
            next_obs = env.step(a)
            next_feat = env.position
            reward = rewarder.step_reward(next_feat)  # PWIL's; 0 for the others
            replay.add(obs, a, next_obs, None, False, 0.0, feat, next_feat, step_reward=reward)
            obs = next_obs
            done_steps += 1
            loop.state.steps = done_steps
            loop.learn()
    after = wasserstein(evaluation_positions(agent), demo_positions)
    return before, after, reference


@pytest.mark.slow
@pytest.mark.parametrize("name", ["gail", "sail", "pwil"])
def test_rewarder_moves_imitator_toward_demonstrations(name: str) -> None:
    before, after, reference = imitate(name, SEED)
    assert before > 10 * reference  # the untrained policy is far from the demonstrations
    assert after < MARGIN * before, (
        f"{name}: W₁ {before:.3f} → {after:.3f} (demonstrations among themselves {reference:.3f})"
    )
