"""The on-board robot: what one robot of the flock runs, and nothing about the others but what
it receives.

A :class:`Robot` holds one robot's estimator (any ``estimator.kind``), its flocking controller
and its offset-point mapping, and is fed what the robot's own sensors and radio give it: its
GPS fix (or none), its range readings to peers (with the positions those peers broadcast),
its odometry, its heading (or none: its own heading belief), and its neighbours'
:class:`Broadcast` messages. Each step it returns the unicycle inputs ``(v, ω)`` and its own
broadcast. It calls the very kernels the simulator's step loop composes over all robots
(:mod:`avtflock.model`, :mod:`avtflock.sensing`, :mod:`avtflock.estimation`; every equation
is written once), on small arrays of its own: row 0 is the robot, further rows its peers or
neighbours, in increasing id order as in the loop. It does not import the simulator.

One step, as in the simulator (:func:`avtflock.simulate`), in two halves:

1. :meth:`Robot.localise` — the prior: the last belief dead-reckoned to ``t`` with the
   odometry measured since the last step (eq. (13)-(14) at the heading the robot steered
   with); then the belief: the GPS fix, or the estimator on this step's ranges (range
   channels and multilateration, eq. (18)-(20); an EKF update; the pose EKF), or the prior.
2. :meth:`Robot.command` — the flocking law on its own belief and its neighbours' broadcast
   ones (eq. (21)-(22), or Olfati-Saber's eq. (9)-(12)), the safety filter when
   ``[safety]`` is enabled, then [v, ω] = Λ⁻¹(θ) u (eq. (16)), saturated.

In the simulator every robot localises, then every robot commands on the others' *current*
beliefs: calling ``localise`` on all robots, then ``command`` with the others'
:meth:`Robot.broadcast` reproduces :func:`avtflock.simulate` (tests/test_onboard.py: 1e-9
over 2 000 steps). :meth:`Robot.update` does both halves with the neighbours' latest
broadcasts, as a ROS 2 node or a Robotarium script would (README, "The on-board robot").

Robot ids are the 0-based rows of the simulator's arrays (the scenario files' ids minus 1),
``0 … robots.count − 1``; any other id is an unknown peer.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from numbers import Integral, Real
from typing import Any

import numpy as np

from avtflock.estimation import registry
from avtflock.estimation.bounds import range_crlb_row
from avtflock.estimation.channels import (
    LEVEL_POSE,
    LEVEL_POSITION,
    LEVEL_RANGE,
    channel_step,
    position_predict,
    position_update,
)
from avtflock.estimation.ekf import isotropic_covariance
from avtflock.estimation.multilateration import multilaterate_row, refine_row, refine_with_bias_row
from avtflock.estimation.pose_ekf import COV as POSE_COV
from avtflock.estimation.pose_ekf import STATE as POSE_STATE
from avtflock.estimation.pose_ekf import pose_ekf_fix, pose_predict, pose_start, pose_update
from avtflock.model.controllers import (
    CONTROLLER_CODES,
    ObstacleArrays,
    controller_command,
    controller_prepare,
)
from avtflock.model.flocking import alpha_row
from avtflock.model.safety import (
    MARGIN_COVARIANCE,
    constraint_capacity,
    position_std,
    safety_filter_row,
)
from avtflock.model.unicycle import integrate_row, offset_inputs, offset_point
from avtflock.onboard._messages import (
    Broadcast,
    Covariance,
    Point,
    _covariance,
    _pair,
    _Peer,
    _real,
)
from avtflock.onboard.records import estimator_parameters, kernel_records

__all__ = [
    "MODE_DEAD_RECKONING",
    "MODE_ESTIMATE",
    "MODE_GPS",
    "Broadcast",
    "Robot",
]

#: :attr:`Robot.mode` values, as in ``SimulationResult.mode``: a GPS fix, an estimate from
#: this step's ranges (multilateration, an EKF update), the dead-reckoned prior.
MODE_GPS, MODE_ESTIMATE, MODE_DEAD_RECKONING = 0, 1, 2


class Robot:
    """One robot of the flock, as it runs on board (module docstring).

    Parameters
    ----------
    robot_id : int
        This robot's id, ``0 … robots.count − 1`` (the simulator's row).
    scenario : Scenario or any object with its sections
        A :class:`~avtflock.sim.scenario.Scenario` (:func:`avtflock.load_scenario`) or any
        object with the same attributes: ``flocking``, ``robots`` (count and the unicycle),
        ``sensors``, ``estimator``, ``safety``, ``obstacles``, ``reference`` and
        ``simulation.dt`` (the control period: the integral of the PI law's first step).
        Only attributes are read.
    position : (x, y)
        The robot's offset point at deployment, m (known: its first prior).
    heading : float
        Its heading at deployment, rad (known: its first heading belief).

    Notes
    -----
    Times ``t`` are seconds and must increase from call to call; the interval between two
    steps is their difference (the first step's controller integrates over
    ``simulation.dt``). The reference q_d(t) of the navigation term is the scenario's.
    """

    def __init__(
        self, robot_id: int, scenario: Any, *, position: Sequence[float], heading: float
    ) -> None:
        count = scenario.robots.count
        if isinstance(robot_id, bool) or not isinstance(robot_id, Integral):
            raise ValueError(f"robot_id: an integer id, got {robot_id!r}")
        if not 0 <= int(robot_id) < count:
            raise ValueError(
                f"robot_id: {robot_id} is not a robot of this scenario (0 … {count - 1})"
            )
        self.id = int(robot_id)
        self._count = int(count)
        x0, y0 = _pair("position", position)
        th0 = _real("heading", heading)
        self._dt = _real("scenario.simulation.dt", scenario.simulation.dt)
        if not self._dt > 0:
            raise ValueError(f"scenario.simulation.dt: a positive period, got {self._dt}")
        records = kernel_records(scenario)
        self._fr = records.flocking
        self._ur = records.unicycle
        self._sr = records.sensors
        self._er = records.estimator
        self._mr = records.multilateration
        self._params = records.estimator_params
        self._sfr = records.safety
        self._controller = CONTROLLER_CODES[scenario.flocking.controller]
        self._obs = ObstacleArrays.of(scenario.obstacles)
        self._n_obs = self._obs.circle_radii.shape[0] + self._obs.wall_starts.shape[0]
        self._reference = scenario.reference
        er = self._er
        self._channels = er.level == LEVEL_RANGE
        self._pos_level = er.level == LEVEL_POSITION
        self._pose_level = er.level == LEVEL_POSE
        self._to_estimates = bool(er.ranges_to_estimates)
        self._gps_var = self._sr.gps_noise_std * self._sr.gps_noise_std
        self._covariance_margin = self._sfr.enabled and self._sfr.margin_mode == MARGIN_COVARIANCE

        entry = registry.get(scenario.estimator.kind)
        section = estimator_parameters(scenario.estimator).get(entry.section)
        prior_std = entry.initial_std(section) if entry.initial_std is not None else 0.0
        # the state, as the loop's (engine._initial_state), for one robot: row 0
        self._prior = np.array([[x0, y0]])  # the deployment point is known
        self._belief = self._prior.copy()
        self._cov = isotropic_covariance(prior_std, 1)
        self._cov_prior = self._cov.copy()
        self._pose_state = np.zeros((1 if self._pose_level else 0, POSE_STATE))
        self._pose_cov = np.zeros((1 if self._pose_level else 0, POSE_COV))
        if self._pose_level:
            pose_start(self._pose_state, self._pose_cov, 0, x0, y0, th0, self._params)
        self._state_size = entry.state_size(section)
        self._channel_of: dict[int, int] = {}  # peer id -> channel column
        self._chan_value = np.zeros((1, 0))
        self._last_seen = np.full((1, 0), -np.inf)
        self._chan_buf = np.full((1, 0, self._state_size), np.nan)
        self._integral = np.zeros((1, 2))
        self._velocity = (0.0, 0.0)  # the last command (the Olfati-Saber law's state)
        self._heading_belief = th0  # dead-reckoned θ̂
        self._heading = th0  # the heading this step steers with
        self._sigma = 0.0
        self._own = (0.0, 0.0)
        self._gps = False
        self._mode = MODE_DEAD_RECKONING
        self._t: float | None = None  # time of the last localise
        self._t_prior: float | None = None  # time the prior is at (None: the start)
        self._t_command: float | None = None  # time of the last command
        self._command = (0.0, 0.0)
        self._inputs = (0.0, 0.0)
        self._safety_status = 0

    # ------------------------------------------------------------------ what it knows

    @property
    def position(self) -> Point:
        """The belief of its offset point, m (what it broadcasts)."""
        return float(self._belief[0, 0]), float(self._belief[0, 1])

    @property
    def covariance(self) -> Covariance | None:
        """The belief's covariance [P_xx, P_xy, P_yy], m² (position and pose level), None for
        a range-level estimator."""
        if self._pos_level:
            return float(self._cov[0, 0]), float(self._cov[0, 1]), float(self._cov[0, 2])
        if self._pose_level:
            c = self._pose_cov[0]
            return float(c[0]), float(c[1]), float(c[POSE_STATE + 1])
        if self._gps:
            return self._gps_var, 0.0, self._gps_var
        return None

    @property
    def prior(self) -> tuple[Point, Covariance | None]:
        """The prior of the current step (the last belief dead-reckoned to it) and its
        covariance (before this step's update; position level, else None): what the
        cooperative estimator's peers use as this robot's anchor position."""
        cov = None
        if self._pos_level:
            c = self._cov_prior[0]
            cov = (float(c[0]), float(c[1]), float(c[2]))
        return (float(self._prior[0, 0]), float(self._prior[0, 1])), cov

    @property
    def heading(self) -> float:
        """The heading it steers with this step, rad: the one given to :meth:`localise`, or its
        belief (dead-reckoned; the pose EKF's own)."""
        return self._heading

    @property
    def mode(self) -> int:
        """:data:`MODE_GPS`, :data:`MODE_ESTIMATE` or :data:`MODE_DEAD_RECKONING` (the codes of
        ``SimulationResult.mode``)."""
        return self._mode

    @property
    def command_velocity(self) -> Point:
        """The last offset-point velocity command u (after the safety filter), m/s."""
        return self._command

    @property
    def inputs(self) -> Point:
        """The last unicycle inputs (v, ω), m/s and rad/s."""
        return self._inputs

    @property
    def safety_status(self) -> int:
        """The safety filter's status at the last command: 0 unchanged, 1 modified (a barrier
        active), 2 infeasible, 3 only the input box active (:mod:`avtflock.model.safety`); 0
        when the filter is off."""
        return self._safety_status

    def broadcast(self) -> Broadcast:
        """What the others need of this robot now (:class:`Broadcast`). Taken after
        :meth:`localise` and before :meth:`command`, as the simulator's robots hear each
        other within a step; after :meth:`command` its ``velocity`` is the new command."""
        return Broadcast(
            self.id, self.position, self.covariance, self._velocity, self._own, self._sigma,
            self._gps,
        )  # fmt: skip

    # ------------------------------------------------------------------ one step

    def update(
        self,
        t: float,
        gps: Sequence[float] | None = None,
        ranges: Iterable[tuple] = (),
        odometry: Sequence[float] | None = None,
        heading: float | None = None,
        neighbours: Iterable[Broadcast] = (),
    ) -> Point:
        """One step: :meth:`localise` then :meth:`command` with ``neighbours`` (the latest
        broadcast of each neighbour heard). Returns the inputs (v, ω)."""
        self.localise(t, gps, ranges, odometry, heading)
        return self.command(neighbours)

    def predict(self, t: float, odometry: Sequence[float]) -> Point:
        """Dead-reckon the last belief to time ``t`` with the odometry (v, ω) measured since
        the last step (m/s, rad/s): the prior of step ``t`` (returned), and the EKFs'
        prediction. :meth:`localise` does it when given ``odometry``; call it first only when
        the priors of all robots are wanted before any of them localises (the cooperative
        estimator in a synchronous step)."""
        t = _real("t", t)
        if self._t is None:
            raise ValueError("odometry: nothing to dead-reckon before the first step")
        if not t > self._t:
            raise ValueError(f"t: must be later than the last step ({self._t}), got {t}")
        if self._t_prior == t:
            raise ValueError(f"t: the prior is already at t = {t}")
        v, w = _pair("odometry", odometry)
        dt = t - self._t
        ur = self._ur
        th = self._heading
        # the pose behind its believed offset point at the heading it steered with
        pose = np.empty((1, 3))
        pose[0, 0], pose[0, 1] = offset_point(
            self._belief[0, 0], self._belief[0, 1], th, -ur.offset
        )
        pose[0, 2] = th
        odo = np.array([[v, w]])
        integrate_row(pose, odo, 0, dt, ur.rk4)
        px, py = offset_point(pose[0, 0], pose[0, 1], pose[0, 2], ur.offset)
        self._heading_belief = float(pose[0, 2])
        if self._pose_level:  # the pose EKF predicts with the odometry (its own heading)
            pose_predict(self._pose_state, self._pose_cov, 0, v, w, dt, ur.offset, self._params)
            if not self._gps:
                px, py = self._pose_state[0, 0], self._pose_state[0, 1]
        if self._pos_level:
            position_predict(self._cov, 0, th, dt, ur.offset, self._er, self._params)
        self._cov_prior[:] = self._cov
        self._prior[0, 0] = px
        self._prior[0, 1] = py
        self._t_prior = t
        return float(px), float(py)

    def localise(
        self,
        t: float,
        gps: Sequence[float] | None = None,
        ranges: Iterable[tuple] = (),
        odometry: Sequence[float] | None = None,
        heading: float | None = None,
    ) -> Point:
        """The first half of a step: this robot's belief at time ``t`` (returned).

        Parameters
        ----------
        t : float
            Time, s (later than the last step's).
        gps : (x, y) or None
            This step's GPS fix of the offset point, m; None: no fix (GPS denied or lost).
        ranges : iterable of (peer, range, position, covariance)
            This step's peers: ``peer`` an id; ``range`` the reading to it, m (None or NaN:
            no reading this step — a range channel still holds its last value, which the
            robot uses at this position); ``position`` (x, y) the peer's broadcast position,
            m; ``covariance`` None when that position is the peer's GPS fix (an anchor),
            else its covariance [P_xx, P_xy, P_yy] or 2 × 2 (a GPS-denied peer, whose
            ranges only the ``cooperative`` estimator uses). Readings taken while the robot
            has a fix are not used (the simulator's GPS robots do not range).
        odometry : (v, ω) or None
            The inputs measured since the last step, m/s and rad/s; required at every step
            but the first, unless :meth:`predict` already moved the prior to ``t``.
        heading : float or None
            The robot's heading, rad (a compass; the simulator's ``sensors.odometry.heading =
            "known"``); None: its belief (dead-reckoned, or the pose EKF's).
        """
        t = _real("t", t)
        fix = None if gps is None else _pair("gps", gps)
        peers = self._peers(ranges)
        head = None if heading is None else _real("heading", heading)
        if self._t is not None and not t > self._t:
            raise ValueError(f"t: must be later than the last step ({self._t}), got {t}")
        if self._t is None and odometry is not None:
            raise ValueError("odometry: nothing to dead-reckon at the first step (give None)")
        if odometry is not None:
            self.predict(t, odometry)
        elif self._t is not None and self._t_prior != t:
            raise ValueError(
                "odometry: the (v, ω) measured since the last step is needed (or call "
                "predict(t, odometry) first)"
            )
        self._t = t
        if fix is not None:
            self._gps_fix(fix)
        else:
            self._estimate(t, peers)
        self._gps = fix is not None
        # the heading it steers with: the one it is given, or its belief
        if head is not None:
            self._heading = head
        elif self._pose_level:
            self._heading = float(self._pose_state[0, 2])
        else:
            self._heading = self._heading_belief
        if self._n_obs > 0:
            self._own = controller_prepare(self._controller, self._belief, 0, self._obs, self._fr)
        return self.position

    def command(
        self, neighbours: Iterable[Broadcast] = (), reference: tuple | None = None
    ) -> Point:
        """The second half of a step: the inputs (v, ω) from this robot's belief and its
        neighbours' broadcasts (:class:`Broadcast`, or tuples of its fields; any order, each
        neighbour once). ``reference``: (q_d, v_d) to use instead of the scenario's at this
        step's time."""
        if self._t is None:
            raise ValueError("command: localise first (no belief yet)")
        nbrs = self._neighbours(neighbours)
        t = self._t
        if reference is None:
            q_ref, v_ref = self._reference.evaluate(t)
            qrx, qry = float(q_ref[0]), float(q_ref[1])
            vrx, vry = float(v_ref[0]), float(v_ref[1])
        else:
            if not isinstance(reference, Sequence) or len(reference) != 2:
                raise ValueError(f"reference: (q_d, v_d), got {reference!r}")
            qrx, qry = _pair("reference q_d", reference[0])
            vrx, vry = _pair("reference v_d", reference[1])
        if self._t_command is None:
            dt = self._dt
        elif t > self._t_command:
            dt = t - self._t_command
        else:
            raise ValueError(f"command: already commanded at t = {t}; localise the next step")
        m = len(nbrs)
        belief = np.empty((m + 1, 2))
        velocity = np.empty((m + 1, 2))
        own = np.empty((m + 1, 2))
        sigma = np.empty(m + 1)
        belief[0] = self._belief[0]
        velocity[0] = self._velocity
        own[0] = self._own
        sigma[0] = self._sigma
        for row, b in enumerate(nbrs, start=1):
            belief[row] = b.position
            velocity[row] = b.velocity
            own[row] = b.obstacle_term
            sigma[row] = b.sigma
        idx = np.arange(1, m + 1, dtype=np.int64)
        alpha = np.zeros((m + 1, 4))
        alpha[0] = alpha_row(belief, velocity, 0, idx, 0, m, self._fr)
        ux, uy = controller_command(
            self._controller, belief, velocity, self._integral, own, alpha, 0, idx, 0, m,
            self._obs, self._n_obs > 0, qrx, qry, vrx, vry, dt, self._fr,
        )  # fmt: skip
        th = self._heading
        status = 0
        if self._sfr.enabled:
            cap = constraint_capacity(
                m, self._obs.circle_radii.shape[0], self._obs.wall_starts.shape[0]
            )
            status, ux, uy = safety_filter_row(
                0, ux, uy, belief, sigma, idx, 0, m, self._obs, th, self._ur, self._sfr,
                np.empty((cap, 2)), np.empty(cap), np.empty(cap),
            )  # fmt: skip
        v, w = offset_inputs(th, ux, uy, self._ur)
        self._t_command = t
        self._command = (float(ux), float(uy))
        self._velocity = self._command
        self._inputs = (float(v), float(w))
        self._safety_status = int(status)
        return self._inputs

    # ------------------------------------------------------------------ the estimator

    def _gps_fix(self, fix: Point) -> None:
        self._belief[0, 0], self._belief[0, 1] = fix
        self._mode = MODE_GPS
        if self._pos_level:
            self._cov[0] = (self._gps_var, 0.0, self._gps_var)
        if self._pose_level:
            pose_ekf_fix(self._pose_state, self._pose_cov, 0, fix[0], fix[1], self._gps_var)
        if self._covariance_margin:
            self._sigma = self._sr.gps_noise_std

    def _estimate(self, t: float, peers: list[_Peer]) -> None:
        """The belief without GPS, from this step's peers (sorted by id): the loop's
        range-channel, raw, EKF and pose-EKF branches for one robot."""
        anchors_ok = [p for p in peers if p.covariance is None]  # GPS fixes
        read = [p for p in (peers if self._to_estimates else anchors_ok) if p.range == p.range]
        belief = self._belief
        if self._pose_level:
            used = 0
            for p in read:
                ax, ay = p.position
                if pose_update(self._pose_state, self._pose_cov, 0, ax, ay, p.range, self._params):
                    used += 1
            belief[0, 0] = self._pose_state[0, 0]
            belief[0, 1] = self._pose_state[0, 1]
            self._mode = MODE_ESTIMATE if used > 0 else MODE_DEAD_RECKONING
            if self._covariance_margin:
                c = self._pose_cov[0]
                self._sigma = position_std(c[0], c[1], c[POSE_STATE + 1])
            return
        if self._pos_level:  # sequential range updates, by anchor id
            belief[0] = self._prior[0]
            anchor_cov = np.zeros((1, 3))
            for p in read:
                ax, ay = p.position
                estimate = p.covariance is not None
                if estimate:
                    anchor_cov[0] = p.covariance
                position_update(
                    belief, self._cov, 0, ax, ay, anchor_cov, 0, estimate, p.range, self._er,
                    self._params,
                )  # fmt: skip
            self._mode = MODE_ESTIMATE if read else MODE_DEAD_RECKONING
            if self._covariance_margin:
                self._sigma = position_std(self._cov[0, 0], self._cov[0, 1], self._cov[0, 2])
            return
        if self._channels:  # each reading into its channel
            for p in read:
                c = self._channel(p.id)
                channel_step(
                    self._chan_value, self._chan_buf, self._last_seen, 0, c, p.range, t,
                    self._er, self._params,
                )  # fmt: skip
            use = []  # every channel read within reset_after whose anchor has GPS
            for p in anchors_ok:
                c = self._channel_of.get(p.id)
                if c is None:
                    continue
                seen = self._last_seen[0, c]
                if seen > -np.inf and t - seen <= self._er.reset_after:
                    use.append((p.position, self._chan_value[0, c]))
        else:  # raw: this step's readings
            use = [(p.position, p.range) for p in read]
        m = len(use)
        anchors = np.empty((m, 2))
        values = np.empty(m)
        for a, (pos, value) in enumerate(use):
            anchors[a] = pos
            values[a] = value
        mr = self._mr
        ok, bx, by, _ = multilaterate_row(
            anchors, values, np.ones(m, dtype=np.bool_), mr.max_condition
        )
        huber = mr.refine > 1
        if ok and mr.refine > 0:
            bx, by = refine_row(
                anchors, values, m, bx, by, mr.refine_iterations, huber, mr.huber_scale
            )
        if ok and mr.range_bias:
            bx, by, _ = refine_with_bias_row(
                anchors, values, m, bx, by, mr.refine_iterations, huber, mr.huber_scale
            )
        if ok:
            belief[0, 0] = bx
            belief[0, 1] = by
            self._mode = MODE_ESTIMATE
        else:
            belief[0] = self._prior[0]
            self._mode = MODE_DEAD_RECKONING
        if self._covariance_margin:  # the snapshot Cramér–Rao bound of this step's ranges
            points = np.array([p.position for p in read], dtype=float).reshape(-1, 2)
            idx = np.arange(points.shape[0], dtype=np.int64)
            b = range_crlb_row(
                points, idx, points.shape[0], belief[0, 0], belief[0, 1], self._sr.range_noise_std
            )
            if b < np.inf:
                self._sigma = float(b)

    def _channel(self, peer: int) -> int:
        """The channel column of ``peer`` (a new, unstarted one at its first reading)."""
        c = self._channel_of.get(peer)
        if c is not None:
            return c
        c = len(self._channel_of)
        if c == self._chan_value.shape[1]:  # grow the arrays (by doubling)
            extra = max(4, c)
            self._chan_value = np.concatenate([self._chan_value, np.zeros((1, extra))], axis=1)
            self._last_seen = np.concatenate(
                [self._last_seen, np.full((1, extra), -np.inf)], axis=1
            )
            self._chan_buf = np.concatenate(
                [self._chan_buf, np.full((1, extra, self._state_size), np.nan)], axis=1
            )
        self._channel_of[peer] = c
        return c

    # ------------------------------------------------------------------ input checks

    def _peer_id(self, name: str, value: Any) -> int:
        if type(value) is not int and (isinstance(value, bool) or not isinstance(value, Integral)):
            raise ValueError(f"{name}: an integer robot id, got {value!r}")
        peer = int(value)
        if peer == self.id:
            raise ValueError(f"{name}: {peer} is this robot's own id")
        if not 0 <= peer < self._count:
            raise ValueError(f"{name}: unknown peer {peer} (robots are 0 … {self._count - 1})")
        return peer

    def _peers(self, ranges: Iterable[tuple]) -> list[_Peer]:
        if ranges is None:
            return []
        out: dict[int, _Peer] = {}
        for a, entry in enumerate(ranges):
            name = f"ranges[{a}]"
            sequence = type(entry) is tuple or (
                not isinstance(entry, str) and isinstance(entry, Sequence)
            )
            if not sequence or len(entry) != 4:
                raise ValueError(
                    f"{name}: a (peer, range, position, covariance) tuple, got {entry!r}"
                )
            peer = self._peer_id(f"{name} peer", entry[0])
            if peer in out:
                raise ValueError(f"{name}: peer {peer} appears twice")
            r = entry[1]
            if r is None or (isinstance(r, Real) and not isinstance(r, bool) and math.isnan(r)):
                r = math.nan
            else:
                r = _real(f"{name} range", r)
                if r < 0:
                    raise ValueError(f"{name} range: a distance ≥ 0, got {r}")
            pos = _pair(f"{name} position", entry[2])
            cov = None if entry[3] is None else _covariance(f"{name} covariance", entry[3])
            out[peer] = _Peer(peer, r, pos, cov)
        return [out[k] for k in sorted(out)]

    def _neighbours(self, neighbours: Iterable[Broadcast]) -> list[Broadcast]:
        if neighbours is None:
            return []
        out: dict[int, Broadcast] = {}
        for a, b in enumerate(neighbours):
            name = f"neighbours[{a}]"
            if not isinstance(b, Broadcast):
                if isinstance(b, str) or not isinstance(b, Sequence):
                    raise ValueError(f"{name}: a Broadcast, got {b!r}")
                try:
                    b = Broadcast(*b)
                except TypeError:
                    raise ValueError(f"{name}: a Broadcast (or its fields), got {b!r}") from None
            peer = self._peer_id(f"{name} id", b.id)
            if peer in out:
                raise ValueError(f"{name}: neighbour {peer} appears twice")
            sigma = _real(f"{name} sigma", b.sigma)
            if sigma < 0:
                raise ValueError(f"{name} sigma: ≥ 0, got {sigma}")
            out[peer] = Broadcast(
                peer,
                _pair(f"{name} position", b.position),
                None if b.covariance is None else _covariance(f"{name} covariance", b.covariance),
                _pair(f"{name} velocity", b.velocity),
                _pair(f"{name} obstacle_term", b.obstacle_term),
                sigma,
                bool(b.gps),
            )
        return [out[k] for k in sorted(out)]
