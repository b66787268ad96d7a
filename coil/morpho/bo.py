"""Bayesian morphology optimisation (the paper's Algorithm 2).

GP surrogate of y(ξ): BoTorch ``SingleTaskGP`` with a Matérn-5/2 ARD kernel (scaled) and a constant
mean, hyper-parameters by maximising the exact marginal likelihood with L-BFGS
(``fit_gpytorch_mll``). Inputs are mapped to the unit cube and outputs standardised, so one set of
kernel settings suits every robot. Only the most recent ``window`` (200) points are used: the
policy keeps improving, so old distances describe a worse policy and deserve less trust. Next ξ =
argmin of the lower confidence bound ``μ − β σ`` (β = 2). Everything runs in float64.

The recommended (best) ξ is, by ``recommend``: ``box`` (the paper's) the posterior-mean
minimiser over the whole box, observed points included; ``tried`` the observed body with the
lowest posterior mean (the standard recommendation under noise: with a handful of observations
the box minimiser can be a corner no episode ever ran on); ``auto`` (the default) ``tried`` below
``auto_threshold`` observations in the GP window (default 10 per morphology parameter), ``box``
from there on. ``auto`` is the rule the evidence supports (issue 16, cheetah-2to3, 10 evaluation
episodes of the same final policy on each body): with 6 observations the tried body scored
better in 5 of 6 runs (W₁ mean 0.63 against 1.02 for the box minimiser, which twice lay at the
bounds, never tried, scoring 1.35 and 2.29), with 12 observations in 2 of 2 (0.70 against 0.83); no
run had the paper's ~75 observations, so from 10 per parameter the paper's rule stays.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch
from botorch.acquisition import PosteriorMean, UpperConfidenceBound
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms.outcome import Standardize
from botorch.optim import optimize_acqf
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.means import ConstantMean
from gpytorch.mlls import ExactMarginalLogLikelihood

from coil.morpho.base import MorphologyOptimizer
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
    """

    name = "bo"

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
    ) -> None:
        super().__init__(space, seed)
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.recommend = check_recommend(recommend)
        self.auto_threshold = check_auto_threshold(auto_threshold)
        self.beta = float(beta)
        self.window = int(window)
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
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        train_x = torch.as_tensor(self.space.to_unit(x), dtype=DTYPE)
        train_y = torch.as_tensor(y, dtype=DTYPE).unsqueeze(-1)
        d = self.space.dim
        model = SingleTaskGP(
            train_x,
            train_y,
            covar_module=ScaleKernel(MaternKernel(nu=2.5, ard_num_dims=d)),
            mean_module=ConstantMean(),
            outcome_transform=Standardize(m=1),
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

    def _minimise(self, acq: Any, seed: int) -> np.ndarray:
        """Multi-start L-BFGS-B on the unit cube, maximising ``acq``; returns ξ in real units."""
        d = self.space.dim
        bounds = torch.stack([torch.zeros(d, dtype=DTYPE), torch.ones(d, dtype=DTYPE)])
        with torch.random.fork_rng(), warnings.catch_warnings():
            torch.manual_seed(seed)
            warnings.simplefilter("ignore", category=RuntimeWarning)
            cand, _ = optimize_acqf(
                acq,
                bounds=bounds,
                q=1,
                num_restarts=self.num_restarts,
                raw_samples=self.raw_samples,
                options={"seed": seed, "maxiter": self.maxiter},
            )
        return self.space.from_unit(cand.detach().squeeze(0).numpy())

    def _extra_state(self) -> dict[str, Any]:
        return {
            "beta": self.beta,
            "window": self.window,
            "num_restarts": self.num_restarts,
            "raw_samples": self.raw_samples,
            "maxiter": self.maxiter,
            "fit_maxiter": self.fit_maxiter,
            "recommend": self.recommend,
            "auto_threshold": self.auto_threshold,
        }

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
        self._cache = None


def check_recommend(rule: str) -> str:
    """``rule`` if it is a recommendation rule, else a ValueError naming the valid ones."""
    if rule not in RECOMMEND_RULES:
        raise ValueError(f"recommend is {rule!r}; expected one of {', '.join(RECOMMEND_RULES)}")
    return rule


def check_auto_threshold(value: int | None) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"auto_threshold is {value!r}; expected an integer >= 1 or None")
    return value
