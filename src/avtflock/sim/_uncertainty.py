"""What each robot knows of its own position error: σ_i for the safety filter's "covariance"
margin (:mod:`avtflock.model.safety`), computed in the step loop (:mod:`avtflock.sim._loop`)
from the robot's own estimator state and this step's readings — never from true positions.

The arguments are the loop's per-robot arrays of this step: GPS flags, the EKFs' covariances,
the GPS fixes (the anchors' broadcast positions), this step's range readings (anchor index and
value per robot), the beliefs after this step's update, the dead-reckoned prediction they were
updated from, and each robot's mode (GPS, multilateration, dead reckoning).
"""

from __future__ import annotations

import math

import numpy as np

from avtflock._jit import kernel
from avtflock.estimation.bounds import range_crlb_row
from avtflock.estimation.pose_ekf import STATE as POSE_STATE
from avtflock.model.safety import position_std

#: A robot's mode this step (as in :mod:`avtflock.sim._loop`): its belief a fix of this step's
#: ranges.
MODE_MULTILATERATION = 1
#: 1/√2: the innovation of two independent errors of equal covariance has twice their variance.
INV_SQRT2 = 1.0 / math.sqrt(2.0)
#: λ, per step: the peak hold decays as λ^k (0: no hold).
INNOVATION_DECAY = 0.0
INNOVATION_WEIGHT = 0.5
RESIDUAL = True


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
            if mode[i] == MODE_MULTILATERATION:
                s = b if b < np.inf else 0.0
                if RESIDUAL:
                    for a in range(n_read[i]):
                        j = read_j[i, a]
                        dx = belief[i, 0] - fix[j, 0]
                        dy = belief[i, 1] - fix[j, 1]
                        s = max(s, abs(read_v[i, a] - math.sqrt(dx * dx + dy * dy)))
                if INNOVATION_WEIGHT > 0.0:
                    dx = belief[i, 0] - predicted[i, 0]
                    dy = belief[i, 1] - predicted[i, 1]
                    s = max(s, INNOVATION_WEIGHT * math.sqrt(dx * dx + dy * dy))
                sigma[i] = max(s, INNOVATION_DECAY * sigma[i])
            elif b < np.inf:
                sigma[i] = b
