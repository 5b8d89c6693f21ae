"""The two objectives of the paper, sampled once per tree period (10 Hz) and summed over an episode.

insertion reward, per sample:
    success_weight                                  once the tree has succeeded (from then on)
  + goal_proximity_weight * exp(-0.5 / 0.4^2 * (d^2 + 0.25))
  + box_distance_weight / (2 * (d + 0.006))
with d the distance (m) from the peg tip to its fully inserted position in the box *where it really is*.

force objective: -force_weight * sum(|Fx| + |Fy| + |Fz|) * tree_dt, the contact force measured
on the peg (not the commanded wrench, which is reported separately). With the defaults
(weight 10, 10 Hz) it equals the plain per-sample sum of the reference. In the recovery
scenarios the force the free arm commands (a push) is added: a recovery that presses harder
than it needs to pays for it, which is what lets the push force be learned.
"""

from __future__ import annotations

import math

import numpy as np

from btmg_cli.scenarios import ObjectiveWeights


class ObjectiveAccumulator:
    def __init__(self, weights: ObjectiveWeights, sample_dt: float) -> None:
        self.weights = weights
        self.sample_dt = sample_dt
        self.insertion_reward = 0.0
        self.contact_force_integral = 0.0
        self.commanded_force_integral = 0.0
        self.recovery_force_integral = 0.0
        self.max_contact_force = 0.0

    def sample(
        self,
        succeeded: bool,
        tip_to_goal: float,
        contact_wrench: np.ndarray,
        commanded_wrench: np.ndarray,
        recovery_force: float = 0.0,
    ) -> None:
        """`recovery_force`: |Fx| + |Fy| + |Fz| (N) the free arm commands now."""
        w = self.weights
        d = tip_to_goal
        reward = w.goal_proximity_weight * math.exp(-0.5 / 0.4**2 * (d * d + 0.25))
        reward += w.box_distance_weight / (2.0 * (d + 0.006))
        if succeeded:
            reward += w.success_weight
        self.insertion_reward += reward
        force = contact_wrench[:3]
        self.contact_force_integral += float(np.abs(force).sum()) * self.sample_dt
        self.commanded_force_integral += float(np.abs(commanded_wrench[:3]).sum()) * self.sample_dt
        self.recovery_force_integral += recovery_force * self.sample_dt
        self.max_contact_force = max(self.max_contact_force, float(np.linalg.norm(force)))

    @property
    def force_objective(self) -> float:
        return -self.weights.force_weight * (self.contact_force_integral + self.recovery_force_integral)
