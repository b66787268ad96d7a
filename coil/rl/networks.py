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
#: Constants of the squashed Gaussian's log-density (the compiled learning step uses them too).
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
LOG_2 = math.log(2.0)


def mlp_forward(net: nn.Sequential, x: Tensor, hidden_dtype: torch.dtype | None) -> Tensor:
    """Run an :func:`mlp`, its hidden layers optionally in a low precision (e.g. bfloat16).

    The output layer always runs in float32 on float32 activations, so values such as Q
    estimates keep full precision; master weights and their gradients stay float32.
    """
    if hidden_dtype is None:
        return net(x)
    *hidden, head = net
    h = x.to(hidden_dtype)
    for layer in hidden:
        if isinstance(layer, nn.Linear):
            h = nn.functional.linear(h, layer.weight.to(hidden_dtype), layer.bias.to(hidden_dtype))
        else:
            h = layer(h)
    return head(h.float())


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """A ReLU multi-layer perceptron with a linear output layer.

    The ReLUs work in place: a linear layer's backward never needs its own output, so this is
    autograd-safe and saves one activation-sized allocation and copy per layer.
    """
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.ReLU(inplace=True)]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class SquashedGaussianActor(nn.Module):
    """π(a | x) = tanh(u), u ~ N(μ(x), σ(x)²): SAC's policy, with actions in [-1, 1].

    The log-density is computed in closed form from the standard-normal noise (no
    ``torch.distributions`` object per call) with the numerically stable tanh correction
    ``log(1 - tanh(u)²) = 2 (log 2 - u - softplus(-2u))``.
    """

    def __init__(
        self,
        in_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        hidden_dtype: torch.dtype | None = None,
    ) -> None:
        super().__init__()
        self.act_dim = act_dim
        self.hidden_dtype = hidden_dtype
        self.net = mlp(in_dim, hidden, 2 * act_dim)

    def forward(
        self,
        x: Tensor,
        deterministic: bool = False,
        with_log_prob: bool = True,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor | None, Tensor]:
        """Return ``(action, log_prob or None, mean_action)``; ``mean_action = tanh(μ)``."""
        mu, log_std = mlp_forward(self.net, x, self.hidden_dtype).chunk(2, dim=-1)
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
            correction = 2.0 * (LOG_2 - u - nn.functional.softplus(-2.0 * u))
            log_prob = (-0.5 * eps.square() - log_std - HALF_LOG_2PI - correction).sum(-1)
        return action, log_prob, mean_action


class EnsembleMLP(nn.Module):
    """``n_members`` independent ReLU MLPs evaluated together with batched matmuls.

    Weights are stored as ``[n_members, in, out]`` and biases as ``[n_members, 1, out]``;
    initialisation matches ``nn.Linear`` (uniform in ±1/sqrt(fan_in)) member by member.
    ``hidden_dtype`` runs the hidden layers in low precision as in :func:`mlp_forward`.
    """

    def __init__(
        self,
        in_dim: int,
        hidden: Sequence[int],
        out_dim: int,
        n_members: int,
        hidden_dtype: torch.dtype | None = None,
    ) -> None:
        super().__init__()
        self.n_members = n_members
        self.hidden_dtype = hidden_dtype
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
        low = self.hidden_dtype
        h = x.unsqueeze(0).expand(self.n_members, *x.shape)
        for i in range(n_layers):
            w, b = params[2 * i], params[2 * i + 1]
            if low is not None:
                last = i == n_layers - 1
                h, w, b = (h.float(), w, b) if last else (h.to(low), w.to(low), b.to(low))
            h = torch.baddbmm(b, h, w)
            if i < n_layers - 1:
                h = h.relu_()  # safe: baddbmm's backward does not need its output
        return h

    def flat_params(self, detach: bool = False) -> list[Tensor]:
        """Parameters in the ``[w0, b0, w1, b1, ...]`` order that :meth:`forward` accepts."""
        out = [t for pair in zip(self.weights, self.biases, strict=True) for t in pair]
        return [t.detach() for t in out] if detach else out
