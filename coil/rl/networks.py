"""Neural networks for SAC: a squashed-Gaussian actor and an ensemble of Q-functions.

The twin critics are one :class:`EnsembleMLP` whose weights are stacked along a leading member
axis, so both Q-functions run as one batched matrix product per layer (``torch.baddbmm``) instead
of two separate networks: half the kernel launches and autograd nodes for the same arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG_2 = math.log(2.0)


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """A plain ReLU multi-layer perceptron with a linear output layer."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.ReLU()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class SquashedGaussianActor(nn.Module):
    """π(a | x) = tanh(u), u ~ N(μ(x), σ(x)²): SAC's policy, with actions in [-1, 1].

    The log-density is computed in closed form from the standard-normal noise (no
    ``torch.distributions`` object per call) with the numerically stable tanh correction
    ``log(1 - tanh(u)²) = 2 (log 2 - u - softplus(-2u))``.
    """

    def __init__(self, in_dim: int, act_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.act_dim = act_dim
        self.net = mlp(in_dim, hidden, 2 * act_dim)

    def forward(
        self,
        x: Tensor,
        deterministic: bool = False,
        with_log_prob: bool = True,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor]:
        """Return ``(action, log_prob or None, mean_action)``; ``mean_action = tanh(μ)``."""
        mu, log_std = self.net(x).chunk(2, dim=-1)
        # Smooth squashing of log σ into [LOG_STD_MIN, LOG_STD_MAX] keeps gradients alive.
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(log_std) + 1.0)
        mean_action = torch.tanh(mu)
        if deterministic:
            u = mu
            eps = torch.zeros_like(mu) if with_log_prob else None
        else:
            eps = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
            u = mu + log_std.exp() * eps
        action = torch.tanh(u)
        log_prob = None
        if with_log_prob:
            assert eps is not None
            correction = 2.0 * (_LOG_2 - u - nn.functional.softplus(-2.0 * u))
            log_prob = (-0.5 * eps.square() - log_std - _HALF_LOG_2PI - correction).sum(-1)
        return action, log_prob, mean_action


class EnsembleMLP(nn.Module):
    """``n_members`` independent ReLU MLPs evaluated together with batched matmuls.

    Weights are stored as ``[n_members, in, out]`` and biases as ``[n_members, 1, out]``;
    initialisation matches ``nn.Linear`` (uniform in ±1/sqrt(fan_in)) member by member.
    """

    def __init__(self, in_dim: int, hidden: Sequence[int], out_dim: int, n_members: int) -> None:
        super().__init__()
        self.n_members = n_members
        self.out_dim = out_dim
        dims = [in_dim, *hidden, out_dim]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(dims[:-1], dims[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.empty(n_members, fan_in, fan_out).uniform_(-bound, bound)
            b = torch.empty(n_members, 1, fan_out).uniform_(-bound, bound)
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(b))

    def forward(self, x: Tensor, params: Sequence[Tensor] | None = None) -> Tensor:
        """Evaluate every member on ``x`` (``[B, in]``, shared) -> ``[n_members, B, out]``.

        ``params`` optionally replaces the parameters, as ``[w0, b0, w1, b1, ...]``; SAC's actor
        loss passes detached copies so that gradients reach the actions but not the critics.
        """
        if params is None:
            params = [t for pair in zip(self.weights, self.biases, strict=True) for t in pair]
        n_layers = len(params) // 2
        h = x.unsqueeze(0).expand(self.n_members, *x.shape)
        for i in range(n_layers):
            h = torch.baddbmm(params[2 * i + 1], h, params[2 * i])
            if i < n_layers - 1:
                h = torch.relu(h)
        return h

    def flat_params(self, detach: bool = False) -> list[Tensor]:
        """Parameters in the ``[w0, b0, w1, b1, ...]`` order that :meth:`forward` accepts."""
        out = [t for pair in zip(self.weights, self.biases, strict=True) for t in pair]
        return [t.detach() for t in out] if detach else out
