"""A ring-buffer replay memory shared by every morphology, with rewards computed at sampling time.

All fields of a transition live side by side in one preallocated float32 matrix (one row per
transition), so sampling a batch is a single fancy-indexing gather and a single host-to-device
copy; the named fields are column views of it.

Row layout, for the cheetah (obs 17, act 6, ξ 6, 24 marker features):
``obs 17 | action 6 | next_obs 17 | xi 6 | feat 24 | next_feat 24 | env_reward, step_reward, done,
absorbing, next_absorbing 5`` = 99 float32 = 396 bytes per transition (1.5 M transitions: 594 MB).

``env_reward`` is the task's own reward; ``step_reward`` the reward a rewarder fixed when the step
was collected (PWIL, whose reward depends on the episode so far), 0 for the others.

Rewards are *not* fixed at insertion: an imitation rewarder changes as its discriminator trains,
so :meth:`ReplayBuffer.sample` can recompute them from the stored marker features.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch
from torch import Tensor

RewardFn = Callable[[Tensor, Tensor, dict[str, Tensor]], Tensor]

_SCALARS = ("env_reward", "step_reward", "done", "absorbing", "next_absorbing")
#: Fields ``add_batch`` fills with zeros when they are not given.
_OPTIONAL = ("step_reward", "absorbing", "next_absorbing")


class ReplayBuffer:
    """Transitions ``(obs, action, next_obs, xi, done, env_reward, step_reward)`` plus marker
    features.

    ``done`` marks *terminal* transitions only (a time-limit truncation is stored with
    ``done=False`` so the critic bootstraps through it). ``absorbing`` / ``next_absorbing`` flag
    DAC absorbing states of ``s`` / ``s'``.
    """

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        act_dim: int,
        morph_dim: int = 0,
        feat_dim: int = 0,
        seed: int | None = None,
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.dims = {
            "obs": int(obs_dim),
            "action": int(act_dim),
            "next_obs": int(obs_dim),
            "xi": int(morph_dim),
            "feat": int(feat_dim),
            "next_feat": int(feat_dim),
        } | dict.fromkeys(_SCALARS, 1)
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.morph_dim, self.feat_dim = int(morph_dim), int(feat_dim)
        self._slices: dict[str, slice] = {}
        start = 0
        for name, width in self.dims.items():
            self._slices[name] = slice(start, start + width)
            start += width
        self.row_width = start
        self._data = np.zeros((self.capacity, self.row_width), dtype=np.float32)
        self.rng = np.random.default_rng(seed)
        self.pos = 0  # next row to write
        self.size = 0  # rows holding data

    @property
    def bytes_per_transition(self) -> int:
        return self.row_width * self._data.itemsize

    @property
    def nbytes(self) -> int:
        return self._data.nbytes

    def __len__(self) -> int:
        return self.size

    def field(self, name: str) -> np.ndarray:
        """A view of one field over the filled rows (storage order, not insertion order)."""
        col = self._data[: self.size, self._slices[name]]
        return col[:, 0] if name in _SCALARS else col

    # ------------------------------------------------------------------ writing

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        next_obs: np.ndarray,
        xi: np.ndarray | None,
        done: bool,
        env_reward: float,
        feat: np.ndarray | None = None,
        next_feat: np.ndarray | None = None,
        absorbing: bool = False,
        next_absorbing: bool = False,
        step_reward: float = 0.0,
    ) -> None:
        """Store one transition; ``xi``, ``feat``, ``next_feat`` may be ``None`` if of width 0."""
        self.add_batch(
            obs=np.asarray(obs)[None],
            action=np.asarray(action)[None],
            next_obs=np.asarray(next_obs)[None],
            xi=None if xi is None else np.asarray(xi)[None],
            done=np.asarray([done]),
            env_reward=np.asarray([env_reward]),
            step_reward=np.asarray([step_reward]),
            feat=None if feat is None else np.asarray(feat)[None],
            next_feat=None if next_feat is None else np.asarray(next_feat)[None],
            absorbing=np.asarray([absorbing]),
            next_absorbing=np.asarray([next_absorbing]),
        )

    def add_terminal(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        xi: np.ndarray | None,
        env_reward: float,
        feat: np.ndarray | None,
        absorbing_feat: np.ndarray | None,
        absorbing_reward: float = 0.0,
        step_reward: float = 0.0,
        absorbing_step_reward: float = 0.0,
    ) -> None:
        """Store a terminal step ``s_{T-1} -a-> s_T`` the DAC way (Kostrikov et al. 2019).

        Two rows: ``s_{T-1} -a-> s_abs`` *not* done, then ``s_abs -0-> s_abs``, not done, so the
        critic bootstraps the absorbing state's value into the states that lead to an ending.
        ``s_abs`` has zero observation (SAC sees it through the absorbing flag) and the
        features ``absorbing_feat`` (zeros with the absorbing indicator set); rewards computed
        at sampling time score it like any other state. ``absorbing_reward`` is the task reward of
        the self-loop; ``step_reward``/``absorbing_step_reward`` the rewarder's stored rewards of
        the two rows (PWIL).
        """
        zeros_obs = np.zeros(self.obs_dim, dtype=np.float32)
        self.add_batch(
            obs=np.stack([np.asarray(obs, dtype=np.float32), zeros_obs]),
            action=np.stack([np.asarray(action, dtype=np.float32), np.zeros(self.act_dim)]),
            next_obs=np.stack([zeros_obs, zeros_obs]),
            xi=None if xi is None else np.stack([xi, xi]),
            done=np.zeros(2),
            env_reward=np.asarray([env_reward, absorbing_reward]),
            step_reward=np.asarray([step_reward, absorbing_step_reward]),
            feat=None if feat is None else np.stack([feat, absorbing_feat]),
            next_feat=None if feat is None else np.stack([absorbing_feat, absorbing_feat]),
            absorbing=np.asarray([0.0, 1.0]),
            next_absorbing=np.asarray([1.0, 1.0]),
        )

    def add_batch(self, **fields: np.ndarray | None) -> None:
        """Store ``n`` transitions given as arrays with a leading dimension ``n``.

        Keys are the field names of :meth:`add`; ``xi``, ``feat``, ``next_feat`` (zero width
        allowed), ``step_reward`` and the ``absorbing`` flags may be omitted.
        """
        unknown = set(fields) - set(self.dims)
        if unknown:
            raise ValueError(f"unknown replay fields {sorted(unknown)}; known: {list(self.dims)}")
        n = _leading_dim(fields)
        rows = np.zeros((n, self.row_width), dtype=np.float32)
        for name, width in self.dims.items():
            value = fields.get(name)
            if value is None:
                if width and name not in _OPTIONAL:
                    raise ValueError(f"replay field {name!r} (width {width}) is missing")
                continue
            arr = np.asarray(value, dtype=np.float32).reshape(n, -1)
            if arr.shape[1] != width:
                raise ValueError(
                    f"replay field {name!r} has width {arr.shape[1]}, buffer expects {width}"
                )
            rows[:, self._slices[name]] = arr
        if n > self.capacity:  # only the newest `capacity` rows would survive
            rows = rows[-self.capacity :]
            n = self.capacity
        first = min(n, self.capacity - self.pos)
        self._data[self.pos : self.pos + first] = rows[:first]
        self._data[: n - first] = rows[first:]
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    # ------------------------------------------------------------------ sampling

    def sample(
        self,
        batch_size: int,
        reward_fn: RewardFn | None = None,
        device: str | torch.device = "cpu",
    ) -> dict[str, Tensor]:
        """A uniformly sampled batch of tensors on ``device``.

        Keys: ``obs, action, next_obs, xi, feat, next_feat`` (``[B, width]``) and ``env_reward,
        done, absorbing, next_absorbing, reward`` (``[B]``). ``reward`` is
        ``reward_fn(feat, next_feat, batch)`` (computed without gradients) when given, else the
        stored environment reward.
        """
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        rows = torch.from_numpy(self._data[idx]).to(device)
        batch = {name: rows[:, sl] for name, sl in self._slices.items()}
        for name in _SCALARS:
            batch[name] = batch[name].squeeze(1)
        if reward_fn is None:
            batch["reward"] = batch["env_reward"]
        else:
            with torch.no_grad():
                reward = reward_fn(batch["feat"], batch["next_feat"], batch)
            if reward.numel() != batch_size:
                raise ValueError(
                    f"reward_fn returned shape {tuple(reward.shape)}, expected ({batch_size},)"
                )
            batch["reward"] = reward.reshape(batch_size).to(rows.dtype)
        return batch

    # ------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict[str, np.ndarray]:
        """Plain numpy arrays (``np.savez``-able, loadable with ``allow_pickle=False``)."""
        state: dict[str, np.ndarray] = {
            name: np.ascontiguousarray(self._data[: self.size, sl])
            for name, sl in self._slices.items()
        }
        state |= {
            "capacity": np.int64(self.capacity),
            "pos": np.int64(self.pos),
            "size": np.int64(self.size),
            "dims": np.array(json.dumps(self.dims)),
            "rng_state": np.array(json.dumps(self.rng.bit_generator.state)),
        }
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output (e.g. an ``np.load``-ed ``.npz``)."""
        dims = json.loads(str(state["dims"]))
        if "step_reward" not in dims:  # written before the column existed: it held zeros
            dims = {**dims, "step_reward": 1}
            state = {**state, "step_reward": np.zeros((int(state["size"]), 1), np.float32)}
        if dims != self.dims:
            raise ValueError(f"replay checkpoint has field widths {dims}; buffer has {self.dims}")
        size, pos = int(state["size"]), int(state["pos"])
        if size > self.capacity:
            raise ValueError(
                f"replay checkpoint holds {size} transitions; capacity is {self.capacity}"
            )
        if int(state["capacity"]) != self.capacity:
            # Different capacity: keep the rows in insertion order, newest last.
            order = (
                np.arange(size) if size < int(state["capacity"]) else np.roll(np.arange(size), -pos)
            )
            pos = size % self.capacity
        else:
            order = np.arange(size)
        self._data[:] = 0.0
        for name, sl in self._slices.items():
            self._data[:size, sl] = np.asarray(state[name], dtype=np.float32)[order]
        self.size, self.pos = size, pos
        rng_state = json.loads(str(state["rng_state"]))
        self.rng = np.random.Generator(getattr(np.random, rng_state["bit_generator"])())
        self.rng.bit_generator.state = rng_state


def _leading_dim(fields: Mapping[str, np.ndarray | None]) -> int:
    sizes = {len(np.asarray(v)) for v in fields.values() if v is not None}
    if len(sizes) != 1:
        raise ValueError(f"replay fields have different lengths: {sorted(sizes)}")
    return sizes.pop()
