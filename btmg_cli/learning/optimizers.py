"""Proposers of the next parameter set: two Bayesian optimizers and random search.

Contract: a proposer is built from the learnable parameters' bounds, the hypervolume reference
point and the success target (the success probability a policy should reach), and proposes
from the history of evaluated sets: their two objectives (the task's reward, to raise; its
cost, to lower) and their successes out of episodes. A proposal is a pure function of
(history, seed): that is what makes an interrupted run resume to the same result, and 1 or N
workers give the same answers.

`bo` (default): constrained expected hypervolume improvement (Emmerich 2006, Gardner 2014).
One Gaussian process per objective and one for reliability (a transformed success fraction);
a candidate's score is the expected hypervolume it adds to the front of successful policies
times the probability that its success rate reaches the target. The front it improves on is the
GP's mean at the successful policies, not their noisy observations: each observation is a few
episodes of fresh randomization, so a lucky one would otherwise set a bar no policy meets.

`parego`: ParEGO (Knowles 2006) as HyperMapper does it: random Tchebyshev weights each
iteration, expected improvement on the scalarized, normalized objectives, plus a penalty in
proportion to how far a policy's success rate falls short of the target, so that doing nothing
(no cost, no reward, trivially Pareto-optimal) never wins.

Both make one iteration in ten (drawn from the iteration's seed) a uniform random pick, which
keeps the GP from settling on one corner. `random` is the baseline every result is compared with.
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
PLAUSIBLE_SUCCESS = 0.3  # EHVI: candidates less likely than this to reach the target do not compete
DEFAULT_SUCCESS_TARGET = 0.9


@dataclass(frozen=True)
class Observation:
    parameters: dict[str, float]  # the learnable ones
    reward: float  # the task's reward, higher is better
    cost: float  # the task's cost (minus its second objective), lower is better
    successes: int  # episodes in which it succeeded
    evaluations: int  # episodes it ran
    successful: bool  # the scenario's learning rule (e.g. 3 of 5)

    def shortfall(self, target: float) -> float:
        """How far the success fraction falls short of `target`, as a share of it (0 when reached)."""
        return max(0.0, target - self.successes / self.evaluations) / target


class Proposer(Protocol):
    """`uses_history` False: it proposes without results (random search), so every iteration of a
    repetition can be proposed, and evaluated, at once. `repetition` says which independent
    repetition the history is of (0, 1, ...), for a proposer that treats them differently."""

    name: str
    specs: tuple[ParameterSpec, ...]
    uses_history: bool

    def propose(self, history: list[Observation], seed: int, repetition: int = 0) -> dict[str, float]: ...


def reliability_score(successes: np.ndarray, evaluations: np.ndarray) -> np.ndarray:
    """What the reliability GP models: the log-odds of the success fraction, smoothed so 0 and n are finite."""
    fraction = (successes + 0.5) / (evaluations + 1.0)
    return np.log(fraction / (1.0 - fraction))


def reliability_threshold(target: float, evaluations: int) -> float:
    """The mean score of a policy that succeeds with probability `target` exactly.

    The smoothed log-odds of k of n is a biased estimate of the log-odds of the rate (5 of 5 is
    only 2.4, and a 90% policy scores 4 of 5 a third of the time), so the GP's mean is compared
    with what a policy at the target scores on average: E[score(K)], K ~ Binomial(n, target).
    """
    from scipy.stats import binom

    counts = np.arange(evaluations + 1)
    scores = reliability_score(counts, np.full(evaluations + 1, evaluations))
    return float((binom.pmf(counts, evaluations, target) * scores).sum())


def random_parameters(specs: tuple[ParameterSpec, ...], seed: int) -> dict[str, float]:
    """A uniform draw inside the bounds (the initial design and random search)."""
    rng = np.random.default_rng(seed)
    return {spec.name: float(rng.uniform(spec.low, spec.high)) for spec in specs}


class ProposerBase:
    """What every proposer is built from: the learnable parameters' bounds, the hypervolume
    reference point and the success target (module docstring)."""

    def __init__(
        self, specs: tuple[ParameterSpec, ...], reference: tuple[float, float], target: float = DEFAULT_SUCCESS_TARGET
    ) -> None:
        self.specs = specs
        self.reference = reference
        self.target = target


class RandomSearch(ProposerBase):
    """The baseline every optimizer result is compared with."""

    name = "random"
    uses_history = False


    def propose(self, history: list[Observation], seed: int, repetition: int = 0) -> dict[str, float]:
        return random_parameters(self.specs, seed)


def tchebyshev(rewards: np.ndarray, costs: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Augmented Tchebyshev scalarization of (-reward, cost), both normalized to [0, 1]."""
    objectives = np.column_stack([-rewards, costs])
    low, high = objectives.min(axis=0), objectives.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    normalized = (objectives - low) / span
    weighted = normalized * weights
    return weighted.max(axis=1) + TCHEBYSHEV_AUGMENTATION * weighted.sum(axis=1)


def scalarize(history: list[Observation], weights: np.ndarray, target: float) -> np.ndarray:
    """What the GP models (lower is better): Tchebyshev value plus the reliability penalty."""
    rewards = np.array([obs.reward for obs in history])
    costs = np.array([obs.cost for obs in history])
    shortfall = np.array([obs.shortfall(target) for obs in history])
    return tchebyshev(rewards, costs, weights) + FAILURE_PENALTY * shortfall


class ParEgoGaussianProcess(ProposerBase):
    name = "parego"
    uses_history = True


    def propose(self, history: list[Observation], seed: int, repetition: int = 0) -> dict[str, float]:
        from skopt import Optimizer  # imported here: only learning needs scikit-optimize
        from skopt.space import Real

        rng = np.random.default_rng(seed)
        if rng.random() < RANDOM_PICK_PROBABILITY:
            return random_parameters(self.specs, int(rng.integers(2**31 - 1)))
        weights = rng.dirichlet(np.ones(2))
        points = [[obs.parameters[spec.name] for spec in self.specs] for obs in history]
        scores = scalarize(history, weights, self.target)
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


class ExpectedHypervolumeImprovement(ProposerBase):
    """Constrained EHVI with skopt's Gaussian processes (Matern 5/2, one length scale per parameter)."""

    name = "bo"
    uses_history = True
    candidates = 2000  # per proposal: uniform draws plus draws around the successful front
    samples = 64  # Monte Carlo draws of (reward, cost) per candidate
    local_scale = 0.05  # of each parameter's range, for the draws around the front

    def __init__(
        self, specs: tuple[ParameterSpec, ...], reference: tuple[float, float], target: float = DEFAULT_SUCCESS_TARGET
    ) -> None:
        super().__init__(specs, reference, target)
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

    def propose(self, history: list[Observation], seed: int, repetition: int = 0) -> dict[str, float]:
        from scipy.stats import norm

        rng = np.random.default_rng(seed)
        if rng.random() < RANDOM_PICK_PROBABILITY:
            return random_parameters(self.specs, int(rng.integers(2**31 - 1)))
        x = np.array([[obs.parameters[spec.name] for spec in self.specs] for obs in history])
        x = (x - self.low) / self.span
        rewards = np.array([obs.reward for obs in history])
        costs = np.array([obs.cost for obs in history])
        successes = np.array([obs.successes for obs in history], dtype=float)
        evaluations = np.array([obs.evaluations for obs in history], dtype=float)
        reliability = reliability_score(successes, evaluations)
        successful = np.array([obs.successful for obs in history])
        models = [self.fit(x, y, int(rng.integers(2**31 - 1))) for y in (rewards, costs, reliability)]
        if successful.any():
            front = np.column_stack([model.predict(x[successful]) for model in models[:2]])
        else:
            front = np.empty((0, 2))

        uniform = rng.random((self.candidates // 2, len(self.specs)))
        centres = x[successful] if successful.any() else x[np.argsort(-reliability, kind="stable")[:5]]
        around = centres[rng.integers(len(centres), size=self.candidates - len(uniform))]
        around = np.clip(around + rng.normal(0.0, self.local_scale, around.shape), 0.0, 1.0)
        candidates = np.vstack([uniform, around])

        (mean_r, std_r), (mean_c, std_c), (mean_q, std_q) = (m.predict(candidates, return_std=True) for m in models)
        draws = rng.standard_normal((2, len(candidates), self.samples))
        improvement = hypervolume_improvement(
            mean_r[:, None] + std_r[:, None] * draws[0], mean_c[:, None] + std_c[:, None] * draws[1], front,
            self.reference,
        ).mean(axis=1)
        threshold = reliability_threshold(self.target, int(evaluations.max()))
        p_reliable = norm.cdf((mean_q - threshold) / np.maximum(std_q, 1e-9))
        # a likely failure never wins on a large but improbable improvement (doing nothing is
        # cheap): only candidates that plausibly reach the target compete, if any do
        plausible = p_reliable >= PLAUSIBLE_SUCCESS
        score = np.where(plausible, improvement * p_reliable, -np.inf) if plausible.any() else p_reliable
        chosen = candidates[int(np.argmax(score))]
        return {
            spec.name: float(np.clip(low + span * value, spec.low, spec.high))
            for spec, low, span, value in zip(self.specs, self.low, self.span, chosen, strict=True)
        }


# The one registry of optimizers, by the name a scenario's `learning.optimizer`, `--optimizer` and
# an experiment's `optimizers` use; the first is the default. `random` is the baseline others are
# compared with (experiment reports).
OPTIMIZERS: dict[str, type[Proposer]] = {
    "bo": ExpectedHypervolumeImprovement,
    "parego": ParEgoGaussianProcess,
    "random": RandomSearch,
}
BASELINE_OPTIMIZER = "random"
