"""Proposers of the next parameter set: ParEGO-style Bayesian optimization and random search.

Both see the same thing: the learnable parameters' bounds and the history of evaluated sets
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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from skills.parameters import ParameterSpec

TCHEBYSHEV_AUGMENTATION = 0.05
FAILURE_PENALTY = 1.1  # per unit of shortfall: above the largest Tchebyshev value (1.05)
RANDOM_PICK_PROBABILITY = 0.1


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

    def __init__(self, specs: tuple[ParameterSpec, ...]) -> None:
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
    name = "bo"

    def __init__(self, specs: tuple[ParameterSpec, ...]) -> None:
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


PROPOSERS: dict[str, type] = {"bo": ParEgoGaussianProcess, "random": RandomSearch}
