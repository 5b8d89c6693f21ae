"""Proposers of the next parameter set: two Bayesian optimizers and random search.

All see the same thing: the learnable parameters' bounds and the history of evaluated sets
with their two objectives (insertion reward, to raise; force cost, to lower). A proposal is a
pure function of (history, seed): that is what makes an interrupted run resume to the same
result, and 1 or N workers give the same answers.

ParEGO (Knowles 2006), as HyperMapper does it: every iteration draws scalarization weights
from a Dirichlet distribution, normalizes both objectives over the history, scalarizes them
with the augmented Tchebyshev function, fits a Gaussian process (Matern 5/2, one length scale
per parameter) to the scalarized values and proposes the maximizer of expected improvement.

Doing nothing (no force, no insertion) costs no force and is trivially Pareto-optimal; a plain
ParEGO spends up to a third of its budget there (measured: 8 of 30 iterations). The goal is
the front of *successful* policies, so a policy that falls short of the inserts it needs gets a
penalty in proportion to the shortfall: one that never inserts scores worse than any
successful one, whatever the weights. As in HyperMapper, one iteration in ten (drawn from the
iteration's seed) is a uniform random pick, which keeps the GP from settling on one corner.

Measured on the baseline (40 x 5, seeds 0-9), this ParEGO found 50% more successful policies
than random search but not a better front: the hypervolume of this problem is carried by one
knee point (high reward at low force), and random weights spend most iterations on the two
ends of the front. So the default `bo` asks the question the front is judged by: one GP per
objective plus one for the success shortfall, and the proposal maximizes the expected
hypervolume improvement over the successful front, times the probability of being successful
(constrained EHVI, Emmerich 2006 / Gardner 2014). ParEGO stays available as `parego`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from skills.parameters import ParameterSpec

TCHEBYSHEV_AUGMENTATION = 0.05
FAILURE_PENALTY = 1.1  # per unit of shortfall: above the largest Tchebyshev value (1.05)
RANDOM_PICK_PROBABILITY = 0.1
PLAUSIBLE_SUCCESS = 0.3  # EHVI: candidates less likely than this to be successful do not compete


@dataclass(frozen=True)
class Observation:
    parameters: dict[str, float]  # the learnable ones
    reward: float  # insertion reward, higher is better
    cost: float  # force cost (minus the force objective), lower is better
    shortfall: float  # inserts missing to count as successful, as a share of those needed (0 if successful)


class Proposer(Protocol):
    name: str

    def propose(self, history: list[Observation], seed: int) -> dict[str, float]: ...


def random_parameters(specs: tuple[ParameterSpec, ...], seed: int) -> dict[str, float]:
    """A uniform draw inside the bounds (the initial design and random search)."""
    rng = np.random.default_rng(seed)
    return {spec.name: float(rng.uniform(spec.low, spec.high)) for spec in specs}


class RandomSearch:
    """The baseline every optimizer result is compared with."""

    name = "random"

    def __init__(self, specs: tuple[ParameterSpec, ...], reference: tuple[float, float]) -> None:
        self.specs = specs

    def propose(self, history: list[Observation], seed: int) -> dict[str, float]:
        return random_parameters(self.specs, seed)


def tchebyshev(rewards: np.ndarray, costs: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Augmented Tchebyshev scalarization of (-reward, cost), both normalized to [0, 1]."""
    objectives = np.column_stack([-rewards, costs])
    low, high = objectives.min(axis=0), objectives.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    normalized = (objectives - low) / span
    weighted = normalized * weights
    return weighted.max(axis=1) + TCHEBYSHEV_AUGMENTATION * weighted.sum(axis=1)


def scalarize(history: list[Observation], weights: np.ndarray) -> np.ndarray:
    """What the GP models (lower is better): Tchebyshev value plus the failure penalty."""
    rewards = np.array([obs.reward for obs in history])
    costs = np.array([obs.cost for obs in history])
    shortfall = np.array([obs.shortfall for obs in history])
    return tchebyshev(rewards, costs, weights) + FAILURE_PENALTY * shortfall


class ParEgoGaussianProcess:
    name = "parego"

    def __init__(self, specs: tuple[ParameterSpec, ...], reference: tuple[float, float]) -> None:
        self.specs = specs

    def propose(self, history: list[Observation], seed: int) -> dict[str, float]:
        from skopt import Optimizer  # imported here: only learning needs scikit-optimize
        from skopt.space import Real

        rng = np.random.default_rng(seed)
        if rng.random() < RANDOM_PICK_PROBABILITY:
            return random_parameters(self.specs, int(rng.integers(2**31 - 1)))
        weights = rng.dirichlet(np.ones(2))
        points = [[obs.parameters[spec.name] for spec in self.specs] for obs in history]
        scores = scalarize(history, weights)
        optimizer = Optimizer(
            [Real(spec.low, spec.high, name=spec.name) for spec in self.specs],
            base_estimator="GP",
            acq_func="EI",
            n_initial_points=0,
            random_state=int(rng.integers(2**31 - 1)),
        )
        optimizer.tell(points, scores.tolist())
        proposal = optimizer.ask()
        # skopt returns numpy scalars; clip guards against round-off at the bounds
        return {
            spec.name: float(np.clip(value, spec.low, spec.high))
            for spec, value in zip(self.specs, proposal, strict=True)
        }


def hypervolume_improvement(
    rewards: np.ndarray, costs: np.ndarray, front: np.ndarray, reference: tuple[float, float]
) -> np.ndarray:
    """Hypervolume each (reward, cost) adds to `front` (rows of reward, cost), elementwise.

    In minimization form (a = -reward, b = cost) the part of a new point's box that the front
    already covers is the hypervolume of the front clipped to that box; clipping keeps the
    front's order, so both are one staircase sum, vectorized over any leading shape.
    """
    a_ref, b_ref = -reference[0], reference[1]
    a = np.minimum(-rewards, a_ref)[..., None]
    b = np.minimum(costs, b_ref)[..., None]
    own = (a_ref - a[..., 0]) * (b_ref - b[..., 0])
    if len(front) == 0:
        return own
    order = np.argsort(-front[:, 0])  # by a = -reward ascending, so cost descending on a front
    fa = np.minimum(-front[order, 0], a_ref)
    fb = np.minimum(front[order, 1], b_ref)
    ca, cb = np.maximum(a, fa), np.maximum(b, fb)
    widths = np.diff(np.concatenate([ca, np.full(ca.shape[:-1] + (1,), a_ref)], axis=-1), axis=-1)
    # on a staircase the lowest cost reached so far is the running minimum
    covered = (widths * (b_ref - np.minimum.accumulate(cb, axis=-1))).sum(axis=-1)
    return own - covered


class ExpectedHypervolumeImprovement:
    """Constrained EHVI with skopt's Gaussian processes (Matern 5/2, one length scale per parameter)."""

    name = "bo"
    candidates = 2000  # per proposal: uniform draws plus draws around the successful front
    samples = 64  # Monte Carlo draws of (reward, cost) per candidate
    local_scale = 0.05  # of each parameter's range, for the draws around the front

    def __init__(self, specs: tuple[ParameterSpec, ...], reference: tuple[float, float]) -> None:
        self.specs = specs
        self.reference = reference
        self.low = np.array([spec.low for spec in specs])
        self.span = np.array([spec.high - spec.low for spec in specs])

    def fit(self, x: np.ndarray, y: np.ndarray, seed: int):
        from sklearn.exceptions import ConvergenceWarning
        from skopt.learning import GaussianProcessRegressor
        from skopt.learning.gaussian_process.kernels import ConstantKernel, Matern

        kernel = ConstantKernel(1.0, (0.01, 100.0)) * Matern(
            length_scale=np.ones(x.shape[1]), length_scale_bounds=(0.01, 10.0), nu=2.5
        )
        # noise="gaussian": skopt fits a noise term and leaves it out of the predictions, so the
        # predicted spread is the uncertainty about the function, not the observation noise
        model = GaussianProcessRegressor(
            kernel=kernel, noise="gaussian", normalize_y=True, n_restarts_optimizer=0, random_state=seed
        )
        with warnings.catch_warnings():  # a length scale at its bound only means "this parameter does not matter"
            warnings.simplefilter("ignore", ConvergenceWarning)
            return model.fit(x, y)

    def propose(self, history: list[Observation], seed: int) -> dict[str, float]:
        from scipy.stats import norm

        rng = np.random.default_rng(seed)
        if rng.random() < RANDOM_PICK_PROBABILITY:
            return random_parameters(self.specs, int(rng.integers(2**31 - 1)))
        x = np.array([[obs.parameters[spec.name] for spec in self.specs] for obs in history])
        x = (x - self.low) / self.span
        rewards = np.array([obs.reward for obs in history])
        costs = np.array([obs.cost for obs in history])
        shortfall = np.array([obs.shortfall for obs in history])
        successful = shortfall == 0
        front = np.column_stack([rewards[successful], costs[successful]])
        models = [self.fit(x, y, int(rng.integers(2**31 - 1))) for y in (rewards, costs, shortfall)]

        uniform = rng.random((self.candidates // 2, len(self.specs)))
        centres = x[successful] if successful.any() else x[np.argsort(shortfall)[:5]]
        around = centres[rng.integers(len(centres), size=self.candidates - len(uniform))]
        around = np.clip(around + rng.normal(0.0, self.local_scale, around.shape), 0.0, 1.0)
        candidates = np.vstack([uniform, around])

        (mean_r, std_r), (mean_c, std_c), (mean_s, std_s) = (m.predict(candidates, return_std=True) for m in models)
        draws = rng.standard_normal((2, len(candidates), self.samples))
        improvement = hypervolume_improvement(
            mean_r[:, None] + std_r[:, None] * draws[0], mean_c[:, None] + std_c[:, None] * draws[1], front,
            self.reference,
        ).mean(axis=1)
        # successful means no shortfall; the smallest observed step of it sets the threshold
        step = shortfall[shortfall > 0].min() if (shortfall > 0).any() else 1.0
        p_success = norm.cdf((0.5 * step - mean_s) / np.maximum(std_s, 1e-9))
        # a likely failure never wins on a large but improbable improvement (doing nothing is
        # cheap): only candidates that are at least plausibly successful compete, if any are
        plausible = p_success >= PLAUSIBLE_SUCCESS
        score = np.where(plausible, improvement * p_success, -np.inf) if plausible.any() else p_success
        chosen = candidates[int(np.argmax(score))]
        return {
            spec.name: float(np.clip(low + span * value, spec.low, spec.high))
            for spec, low, span, value in zip(self.specs, self.low, self.span, chosen, strict=True)
        }


PROPOSERS: dict[str, type] = {
    "bo": ExpectedHypervolumeImprovement,
    "parego": ParEgoGaussianProcess,
    "random": RandomSearch,
}
