"""Bayesian morphology optimisation (the paper's Algorithm 2).

GP surrogate of y(ξ): BoTorch ``SingleTaskGP`` with a Matérn-5/2 ARD kernel (scaled) and a constant
mean (``gp="matern"``, the paper's), or with BoTorch's own default kernel and likelihood
(``gp="default"``: an RBF ARD kernel whose lengthscale prior grows with the dimension, after
Hvarfner et al. 2024, so that with a few dozen noisy scores the GP does not settle on ignoring
most parameters), with hyper-parameters by maximising the exact marginal likelihood with L-BFGS
(``fit_gpytorch_mll``). Inputs are mapped to the unit cube and outputs standardised, so one set of
kernel settings suits every robot. Only the most recent ``window`` (200) points are used: the
policy keeps improving, so old distances describe a worse policy and deserve less trust. Next ξ =
argmin of the lower confidence bound ``μ − β σ`` (β = 2). Everything runs in float64.

The recommended (best) ξ is, by ``recommend``: ``box`` (the paper's) the posterior-mean
minimiser over the whole box, observed points included; ``tried`` the observed body with the
lowest posterior mean (the standard recommendation under noise: with a handful of observations
the box minimiser can be a corner no episode ever ran on); ``auto`` (the default) ``tried`` below
``auto_threshold`` observations in the GP window (default 10 per morphology parameter), ``box``
from there on. Why ``auto``: with few observations the GP's posterior mean is poorly pinned down
away from the data, so its box minimiser often lies at a bound no episode ever ran on, while the
best tried body has at least been measured; with enough observations per parameter the paper's
rule is kept. The evidence (the same final policy evaluated on both bodies) is in the
reproduction report, ``docs/results/reproduction.md``.

Probe observations (see :mod:`coil.morpho.base`) are a different measurement of a
related quantity: one deterministic episode of the current policy on a body it may never have
trained on, against a training block's stochastic episodes while the policy learns on it. So they
are neither merged with the blocks nor given a guessed noise level: while the GP window holds a
probe, the GP gets a 7th input, the kind flag (0 block, 1 probe), with its own ARD lengthscale, and
a mean with a learnt offset for probes (:class:`KindMean`). The offset takes the systematic gap
(deterministic actions, no learning on the body); the flag's lengthscale lets the marginal
likelihood decide how much the two kinds share beyond it (long: the same function, short:
unrelated, and probes stop steering). Everything BO decides is still about blocks: the next body
minimises the LCB on the block slice (flag 0), probe candidates are the top-q of the batch LCB
(qUCB of −y, BoTorch) on that slice, i.e. the bodies BO is considering for training, and the
recommendation ranks the window's bodies (probed ones included: an episode ran on them) by the
block slice's posterior mean. Without a probe in the window every step is the plain GP above,
bit for bit.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch
from botorch.acquisition import PosteriorMean, UpperConfidenceBound, qUpperConfidenceBound
from botorch.acquisition.fixed_feature import FixedFeatureAcquisitionFunction
from botorch.acquisition.objective import ScalarizedPosteriorTransform
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms.outcome import Standardize
from botorch.optim import optimize_acqf
from botorch.sampling import SobolQMCNormalSampler
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.means import ConstantMean, Mean
from gpytorch.mlls import ExactMarginalLogLikelihood

from coil.morpho.base import MorphologyOptimizer, at_least
from coil.robots.morphology import MorphologySpace

DTYPE = torch.float64
RECOMMEND_RULES = ("box", "tried", "auto")
# ``auto``: with fewer than this many observations per dimension the GP's box minimiser is not
# trusted (10 d is the usual size of a GP's initial design; the paper's full cheetah runs have
# about 75 observations in 6 dimensions).
AUTO_PER_DIM = 10


class BayesianOptimizer(MorphologyOptimizer):
    """GP + LCB Bayesian optimisation over the morphology box.

    Args:
        beta: LCB exploration weight β in ``μ − β σ`` (paper: 2).
        window: number of most recent history points the GP is fitted on (paper: 200).
        num_restarts, raw_samples, maxiter: multi-start L-BFGS-B settings for minimising the
            acquisition and the posterior mean (fewer make it faster, e.g. in tests).
        fit_maxiter: cap on the hyper-parameter L-BFGS iterations (``None``: BoTorch's default).
        recommend: the best-ξ rule, one of ``box``, ``tried``, ``auto`` (see the module text).
        auto_threshold: observations (in the GP window) from which ``auto`` recommends like
            ``box`` (``None``: ``AUTO_PER_DIM`` × the number of morphology parameters).
        gp: the kernel, ``matern`` (Matérn-5/2 ARD, scaled; the paper's) or ``default``
            (BoTorch's default GP: dimension-scaled lengthscale priors).
    """

    name = "bo"
    # What the state holds: the settings (the GP is refitted from the history on resume).
    _SETTINGS = (
        "beta",
        "window",
        "num_restarts",
        "raw_samples",
        "maxiter",
        "fit_maxiter",
        "recommend",
        "auto_threshold",
        "gp",
    )

    def __init__(
        self,
        space: MorphologySpace,
        seed: int = 0,
        beta: float = 2.0,
        window: int = 200,
        num_restarts: int = 10,
        raw_samples: int = 512,
        maxiter: int = 200,
        fit_maxiter: int | None = None,
        recommend: str = "auto",
        auto_threshold: int | None = None,
        gp: str = "matern",
    ) -> None:
        super().__init__(space, seed)
        self.gp = check_gp(gp)
        self.window = at_least("window", window, 1)
        self.recommend = check_recommend(recommend)
        self.auto_threshold = check_auto_threshold(auto_threshold)
        self.beta = float(beta)
        self.num_restarts = int(num_restarts)
        self.raw_samples = int(raw_samples)
        self.maxiter = int(maxiter)
        self.fit_maxiter = None if fit_maxiter is None else int(fit_maxiter)
        self._cache: tuple[bytes, SingleTaskGP] | None = None

    # -- surrogate --------------------------------------------------------------------------
    def fit(self, x: np.ndarray, y: np.ndarray) -> SingleTaskGP:
        """Fit (or reuse) the GP on the last ``window`` points; deterministic given the data."""
        x, y = x[-self.window :], y[-self.window :]
        key = x.tobytes() + y.tobytes()
        train_x = torch.as_tensor(self.space.to_unit(x), dtype=DTYPE)
        return self._fit(key, train_x, y, ConstantMean)

    def fit_kinds(self, x: np.ndarray, y: np.ndarray, probe: np.ndarray) -> SingleTaskGP:
        """The GP of blocks and probes together (last ``window`` points): inputs ξ in the unit
        cube and the kind flag (1: probe), mean :class:`KindMean`; fitted as :meth:`fit`."""
        x, y, probe = x[-self.window :], y[-self.window :], probe[-self.window :]
        flag = probe.astype(np.float64)[:, None]
        train_x = torch.as_tensor(np.hstack([self.space.to_unit(x), flag]), dtype=DTYPE)
        return self._fit(b"kinds" + train_x.numpy().tobytes() + y.tobytes(), train_x, y, KindMean)

    def _fit(self, key: bytes, train_x: torch.Tensor, y: np.ndarray, mean: type) -> SingleTaskGP:
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        train_y = torch.as_tensor(y, dtype=DTYPE).unsqueeze(-1)
        kernel = {}  # gp="default": BoTorch's own kernel and priors
        if self.gp == "matern":
            kernel["covar_module"] = ScaleKernel(
                MaternKernel(nu=2.5, ard_num_dims=train_x.shape[-1])
            )
        model = SingleTaskGP(
            train_x, train_y, mean_module=mean(), outcome_transform=Standardize(m=1), **kernel
        )
        mll = ExactMarginalLogLikelihood(model.likelihood, model)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed)  # fit_gpytorch_mll's retries draw random restarts
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=RuntimeWarning)
                kwargs = {}
                if self.fit_maxiter is not None:
                    kwargs["optimizer_kwargs"] = {"options": {"maxiter": self.fit_maxiter}}
                fit_gpytorch_mll(mll, **kwargs)
        model.eval()
        self._cache = (key, model)
        return model

    # -- MorphologyOptimizer ----------------------------------------------------------------
    def _propose(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        model = self.fit(x, y)
        # BoTorch's UCB is mean + sqrt(beta) * sigma; maximize=False gives -mean + sqrt(beta)*sigma
        # = -(μ − √beta σ), so beta = β² makes maximising it minimise the paper's LCB μ − β σ.
        acq = UpperConfidenceBound(model, beta=self.beta**2, maximize=False)
        return self._minimise(acq, seed=int(self.rng.integers(2**31 - 1)))

    def rule(self, n: int) -> str:
        """The rule (``box`` or ``tried``) the recommendation follows with ``n`` observations."""
        if self.recommend != "auto":
            return self.recommend
        threshold = self.auto_threshold or AUTO_PER_DIM * self.space.dim
        return "box" if min(n, self.window) >= threshold else "tried"

    def _best(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.rule(len(y)) == "tried":
            return self.best_tried(x, y)
        return self.best_box(x, y)

    def best_tried(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The observed body (in the GP window) with the lowest posterior mean."""
        model = self.fit(x, y)
        acq = PosteriorMean(model, maximize=False)  # returns −μ
        train_x = model.train_inputs[0]
        with torch.no_grad():
            values = acq(train_x.unsqueeze(1))
        return x[-self.window :][int(torch.argmax(values))].copy()

    def best_box(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Minimiser of the GP posterior mean over the box; the observed points are candidates
        too."""
        model = self.fit(x, y)
        acq = PosteriorMean(model, maximize=False)  # returns −μ
        # A fixed seed: asking for the best must not shift the proposal sequence.
        u = self.space.to_unit(self._minimise(acq, seed=self.seed))
        train_x = model.train_inputs[0]
        cands = torch.cat([torch.as_tensor(u, dtype=DTYPE).unsqueeze(0), train_x])
        with torch.no_grad():
            values = acq(cands.unsqueeze(1))
        return self.space.from_unit(cands[int(torch.argmax(values))].numpy())

    def _minimise(self, acq: Any, seed: int, q: int = 1) -> np.ndarray:
        """Multi-start L-BFGS-B on the unit cube, maximising ``acq``; returns ξ in real units
        (``q`` > 1: the jointly optimised batch, ``(q, d)``)."""
        d = self.space.dim
        bounds = torch.stack([torch.zeros(d, dtype=DTYPE), torch.ones(d, dtype=DTYPE)])
        with torch.random.fork_rng(), warnings.catch_warnings():
            torch.manual_seed(seed)
            warnings.simplefilter("ignore", category=RuntimeWarning)
            cand, _ = optimize_acqf(
                acq,
                bounds=bounds,
                q=q,
                num_restarts=self.num_restarts,
                raw_samples=self.raw_samples,
                options={"seed": seed, "maxiter": self.maxiter},
            )
        cand = cand.detach()
        return self.space.from_unit((cand.squeeze(0) if q == 1 else cand).numpy())

    # -- probe observations -----------------------------------------------------------------
    def _window(self, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
        return tuple(a[-self.window :] for a in arrays)

    def _block_slice(self, acq: Any) -> Any:
        """``acq`` of the kinds GP on blocks (flag fixed at 0), over ξ alone."""
        d = self.space.dim
        return FixedFeatureAcquisitionFunction(acq, d=d + 1, columns=[d], values=[0.0])

    def _propose_with_probes(self, x: np.ndarray, y: np.ndarray, probe: np.ndarray) -> np.ndarray:
        x, y, probe = self._window(x, y, probe)
        if not probe.any():  # probes only before the window: the plain GP
            return self._propose(x, y)
        acq = UpperConfidenceBound(self.fit_kinds(x, y, probe), beta=self.beta**2, maximize=False)
        return self._minimise(self._block_slice(acq), seed=int(self.rng.integers(2**31 - 1)))

    def _best_with_probes(self, x: np.ndarray, y: np.ndarray, probe: np.ndarray) -> np.ndarray:
        n = len(y)
        x, y, probe = self._window(x, y, probe)
        if not probe.any():
            return self._best(x, y)
        mean = self._block_slice(PosteriorMean(self.fit_kinds(x, y, probe), maximize=False))
        units = torch.as_tensor(self.space.to_unit(x), dtype=DTYPE)
        box = self.rule(n) == "box"
        if box:  # the paper's rule: the box minimiser, the observed bodies as candidates too
            u = torch.as_tensor(self.space.to_unit(self._minimise(mean, seed=self.seed)))
            units = torch.cat([u.to(DTYPE).unsqueeze(0), units])
        with torch.no_grad():
            i = int(torch.argmax(mean(units.unsqueeze(1))))  # PosteriorMean(maximize=False): −μ
        if box and i == 0:
            return self.space.from_unit(units[0].numpy())
        return x[i - int(box)].copy()

    def _probe_candidates(
        self, x: np.ndarray, y: np.ndarray, probe: np.ndarray, q: int, rng: np.random.Generator
    ) -> np.ndarray:
        """The top ``q`` of the batch LCB on the block slice: the bodies BO would train next."""
        seed = int(rng.integers(2**31 - 1))
        x, y, probe = self._window(x, y, probe)
        if probe.all():  # no block to model yet
            return super()._probe_candidates(x, y, probe, q, rng)
        kinds = bool(probe.any())
        model = self.fit_kinds(x, y, probe) if kinds else self.fit(x, y)
        acq = qUpperConfidenceBound(
            model,
            beta=self.beta**2,  # qUCB's spread term averages to √beta σ per point, as UCB's
            sampler=SobolQMCNormalSampler(torch.Size([256]), seed=seed),
            posterior_transform=ScalarizedPosteriorTransform(torch.tensor([-1.0], dtype=DTYPE)),
        )
        cands = self._minimise(self._block_slice(acq) if kinds else acq, seed=seed, q=q)
        return cands.reshape(q, self.space.dim)

    def _extra_state(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self._SETTINGS}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.beta = float(state["beta"])
        self.window = int(state["window"])
        self.num_restarts = int(state["num_restarts"])
        self.raw_samples = int(state["raw_samples"])
        self.maxiter = int(state["maxiter"])
        self.fit_maxiter = None if state["fit_maxiter"] is None else int(state["fit_maxiter"])
        # Checkpoints written before the option existed recommend like ``box``.
        self.recommend = check_recommend(state.get("recommend", "box"))
        self.auto_threshold = check_auto_threshold(state.get("auto_threshold"))
        self.gp = check_gp(state.get("gp", "matern"))
        self._cache = None


class KindMean(Mean):
    """A constant mean plus a learnt offset where the last input (the kind flag) is 1: the
    systematic gap between probe and block observations (see the module text)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_parameter("constant", torch.nn.Parameter(torch.zeros(())))
        self.register_parameter("offset", torch.nn.Parameter(torch.zeros(())))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.constant + self.offset * x[..., -1]


def check_recommend(rule: str) -> str:
    """``rule`` if it is a recommendation rule, else a ValueError naming the valid ones."""
    if rule not in RECOMMEND_RULES:
        raise ValueError(f"recommend is {rule!r}; expected one of {', '.join(RECOMMEND_RULES)}")
    return rule


GP_KINDS = ("matern", "default")


def check_gp(kind: str) -> str:
    """``kind`` if it names a GP of :class:`BayesianOptimizer`, else a ValueError naming them."""
    if kind not in GP_KINDS:
        raise ValueError(f"gp is {kind!r}; expected one of {', '.join(GP_KINDS)}")
    return kind


def check_auto_threshold(value: int | None) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"auto_threshold is {value!r}; expected an integer >= 1 or None")
    return value
