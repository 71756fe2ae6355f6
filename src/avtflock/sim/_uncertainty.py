"""What each robot knows of its own position error: σ_i for the safety filter's "covariance"
margin (:mod:`avtflock.model.safety`), computed in the step loop (:mod:`avtflock.sim._loop`)
from the robot's own estimator state and this step's readings — never from true positions.

The arguments are the loop's per-robot arrays of this step: GPS flags, the EKFs' covariances,
the GPS fixes (the anchors' broadcast positions), this step's range readings (anchor index and
value per robot), the beliefs after this step's update, the dead-reckoned prediction they were
updated from, and each robot's mode (GPS, multilateration, dead reckoning).

Tried and not kept (issue 13; ``paper-safe``, ``estimator.kind = "raw"``, ``sensors.gps.never
= [4, 5, 6]``, seeds 0–39, runs with a collision / with a robot inside the obstacle; margin
``"none"``: 15 / 19, this module's bound at k = 2: 28 / 5). σ_i grown with what the robot can
see of its estimator's inconsistency: the innovation ‖q̂_i − q̂_i⁻‖/√2 of its fix against its
dead-reckoned prediction held with a 2 s decaying maximum, 29 / 1 (the flock broken, final
goal error 7.4 m on average); the largest range residual |r_ij − ‖q̂_i − p_j‖| (a lower bound
of ‖e_i‖ up to the range noise, 1-Lipschitz distance) with half the innovation, 26 / 0 at
k = 2 (goal error 3.1 m), 24 / 7 at k = 1. Every larger σ means larger robust margins, which
push robots apart and to the flock's edge where their anchors' geometry is worse; the
collisions left are chiefly the raw fix's jumps and its steady bias with two anchors, which
no per-robot σ on beliefs turns into a barrier that keeps the true distance (README, "Safety
filter").
"""

from __future__ import annotations

import numpy as np

from avtflock._jit import kernel
from avtflock.estimation.bounds import range_crlb_row
from avtflock.estimation.pose_ekf import STATE as POSE_STATE
from avtflock.model.safety import position_std


@kernel(_nrt=False)
def position_stds(
    sigma, avail, cov, pose_cov, pos_level, pose_level, fix, read_j, read_v, n_read, belief,
    predicted, mode, sr,
) -> None:  # fmt: skip
    """σ_i, the std of each robot's position estimate, for the safety filter's "covariance"
    margin (model/safety.py), from what the robot knows: a GPS robot σ_GPS; the EKFs √λ_max of
    their 2 × 2 position covariance; the range-level estimators (no covariance of their own)
    the snapshot Cramér–Rao bound of this step's ranges, σ_r √trace(J⁻¹) at the belief
    (estimation/bounds.py) — the least any estimator from those ranges can be off; with fewer
    than two usable ranges the last value is kept (0 before any)."""
    for i in range(sigma.shape[0]):
        if avail[i]:
            sigma[i] = sr.gps_noise_std
        elif pos_level:
            sigma[i] = position_std(cov[i, 0], cov[i, 1], cov[i, 2])
        elif pose_level:
            sigma[i] = position_std(pose_cov[i, 0], pose_cov[i, 1], pose_cov[i, POSE_STATE + 1])
        else:
            b = range_crlb_row(fix, read_j[i], n_read[i], belief[i, 0], belief[i, 1],
                               sr.range_noise_std)  # fmt: skip
            if b < np.inf:
                sigma[i] = b
