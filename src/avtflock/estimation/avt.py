"""Adaptive Value Tracking (AVT): a sign-driven search for a moving scalar.

The paper (§4.2, Algorithm 1) runs one AVT per robot pair to smooth noisy range
measurements before multilateration. This module holds:

* :class:`AdaptiveValueTracker`, a plain scalar object written to read like the
  rule it implements: the public API and the independent check of the kernels.
* The kernels the simulator runs (:func:`avt_start`, :func:`avt_update`,
  :func:`avt_feedback`), compiled with numba, on one channel's scalars with the
  parameters as an :class:`AVTRecord`; the tests check them bit for bit against
  the scalar class.

Step rule, from the previous feedback ``p`` and the current feedback ``f``
(NOTES.md, "Adaptive Value Tracking"):

=============================  ==========================================
case                           step update
=============================  ==========================================
``f`` is PRESERVE              Δ ← Δ / λ_dec, and v does not move
``p`` is none (first call)     Δ unchanged
``p`` is PRESERVE              Δ unchanged (Δ · λ_inc if
                               ``boost_after_preserve``)
``p == f``                     Δ ← Δ · λ_inc
``p == -f``                    Δ ← Δ / λ_dec
=============================  ==========================================

then Δ ← clamp(Δ, Δ_min, Δ_max) and v ← clamp(v + f · Δ, v_min, v_max), with
INCREASE = +1, DECREASE = −1, PRESERVE = 0; ``f`` becomes the new ``p``.

Precision. §4.2 says the tracker ensures |v_t − v*| ≤ Δ_min. On a constant target
with this step rule that holds on average, not at every step: the tracker ends
either on a 2-cycle (errors e and Δ_min − e) or on a 4-cycle with steps
Δ_min, 2Δ_min, Δ_min, 2Δ_min whose errors reach 2Δ_min − e; the mean |error| over
the cycle is ≤ Δ_min in both cases (tests: ``test_known_limit_cycle_exceeds_delta_min``,
``test_converges_on_constant_target``). A tolerance band ≥ Δ_min makes it settle
and emit PRESERVE.

References
----------
.. [1] Seed paper (/work/shared/paper/seed-paper.txt), §4.2 "Drone Ranging
   Estimation Using Adaptive Value Tracking (AVT)" and Algorithm 1.
.. [2] /work/shared/paper/NOTES.md, "Adaptive Value Tracking (§4.2,
   Algorithm 1)": step rule, value rule, tolerance band, defaults, and the
   warning that the tracker is sign-based (Δ_min must be well below the noise).
.. [3] K. S. Yildirim and Ö. Gürcan, "Efficient time synchronization in a
   wireless sensor network by adaptive value tracking", IEEE Trans. Wireless
   Commun. 13:3650–3664, 2014.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Annotated, Literal, NamedTuple

from annotated_types import Ge, Gt

from avtflock._jit import kernel
from avtflock.estimation._plugin import Estimator

__all__ = [
    "DEFAULT_DECREASE_FACTOR",
    "DEFAULT_INCREASE_FACTOR",
    "NO_FEEDBACK",
    "AVTParams",
    "AVTRecord",
    "AdaptiveValueTracker",
    "Feedback",
    "avt_feedback",
    "avt_start",
    "avt_update",
]

#: λ_inc of the reference library (NOTES.md): step growth on a repeated direction.
DEFAULT_INCREASE_FACTOR: float = 2.0
#: λ_dec of the reference library (NOTES.md): step shrink on a reversal or PRESERVE.
DEFAULT_DECREASE_FACTOR: float = 3.0
#: Code of a channel's last feedback meaning "no feedback yet".
NO_FEEDBACK: int = 2


class Feedback(enum.IntEnum):
    """Feedback given to an AVT by its owner (paper §4.2: ↑, ↓, ≈).

    The integer values are the direction in which the value moves, and are the
    codes the kernels use (:func:`avt_feedback`).
    """

    DECREASE = -1
    PRESERVE = 0
    INCREASE = 1


# ---------------------------------------------------------------------------
# Validation shared by the scalar class and AVTParams (one set of messages).
# ---------------------------------------------------------------------------


def _check_config(
    v_min: float,
    v_max: float,
    delta_min: float,
    delta_max: float,
    increase_factor: float,
    decrease_factor: float,
) -> None:
    # Written as `not (ok)` so that NaN fails every check.
    if not (math.isfinite(v_min) and math.isfinite(v_max) and v_min < v_max):
        raise ValueError(
            f"v_min and v_max must be finite with v_min < v_max (got v_min={v_min!r}, "
            f"v_max={v_max!r})"
        )
    if not (0.0 < delta_min < delta_max):
        raise ValueError(
            f"delta_min must be > 0 and < delta_max (got delta_min={delta_min!r}, "
            f"delta_max={delta_max!r})"
        )
    if not math.isfinite(delta_max):
        raise ValueError(f"delta_max must be finite (got {delta_max!r})")
    if not (1.0 < increase_factor < math.inf):
        raise ValueError(f"increase_factor must be finite and > 1 (got {increase_factor!r})")
    if not (1.0 < decrease_factor < math.inf):
        raise ValueError(f"decrease_factor must be finite and > 1 (got {decrease_factor!r})")


def _check_tolerance(tolerance: float) -> None:
    if not (0.0 <= tolerance < math.inf):
        raise ValueError(f"tolerance must be finite and >= 0 (got {tolerance!r})")


def _check_initial_delta(initial_delta: float, delta_min: float, delta_max: float) -> None:
    if not (delta_min <= initial_delta <= delta_max):
        raise ValueError(
            f"initial_delta must be within [delta_min, delta_max] = [{delta_min!r}, "
            f"{delta_max!r}] (got {initial_delta!r})"
        )


# ---------------------------------------------------------------------------
# Scalar reference implementation
# ---------------------------------------------------------------------------


class AdaptiveValueTracker:
    """One Adaptive Value Tracker: a value v searched for in [v_min, v_max].

    Parameters
    ----------
    v_min, v_max : float
        Search space [v_min, v_max] of the value (units of the tracked
        quantity, e.g. m for a range). Finite, ``v_min < v_max``.
    delta_min, delta_max : float
        Bounds of the adjustment step Δ, same units as the value,
        ``0 < delta_min < delta_max``. Δ_min is the precision: on a constant
        target the tracker settles within about Δ_min of it. NOTES.md: the
        reference library's default is 1 % of the range, and because the
        tracker only uses the sign of the error, Δ_min must be well below the
        measurement noise or the output is noisier than the raw data.
    initial : float, optional
        Starting value, within [v_min, v_max]. Default mid-range,
        ``(v_min + v_max) / 2`` (reference library default).
    initial_delta : float, optional
        Starting step, within [delta_min, delta_max]. Default ``delta_max``.
    increase_factor : float, default 2.0
        λ_inc > 1: step growth when the same direction is given twice.
    decrease_factor : float, default 3.0
        λ_dec > 1: step shrink on a reversal and on every PRESERVE.
    boost_after_preserve : bool, default False
        If True, a direction given right after a PRESERVE multiplies Δ by
        λ_inc, as the reference library's code does. The default keeps Δ
        unchanged there, as its documentation and the time-synchronisation
        implementations do (NOTES.md).

    Raises
    ------
    ValueError
        If an argument is outside its allowed range; the message names it.

    Notes
    -----
    The first feedback leaves Δ unchanged if it is a direction, and divides it
    by λ_dec if it is PRESERVE (PRESERVE always shrinks the step).

    References
    ----------
    Seed paper §4.2 and Algorithm 1; NOTES.md "Adaptive Value Tracking";
    Yildirim & Gürcan (2014).

    Examples
    --------
    >>> avt = AdaptiveValueTracker(0.0, 10.0, 0.1, 4.0, initial=5.0, initial_delta=1.0)
    >>> avt.adjust(Feedback.INCREASE), avt.adjust(Feedback.INCREASE)
    (6.0, 8.0)
    """

    __slots__ = (
        "_v_min",
        "_v_max",
        "_delta_min",
        "_delta_max",
        "_increase_factor",
        "_decrease_factor",
        "_boost_after_preserve",
        "_value",
        "_delta",
        "_last_feedback",
    )

    def __init__(
        self,
        v_min: float,
        v_max: float,
        delta_min: float,
        delta_max: float,
        *,
        initial: float | None = None,
        initial_delta: float | None = None,
        increase_factor: float = DEFAULT_INCREASE_FACTOR,
        decrease_factor: float = DEFAULT_DECREASE_FACTOR,
        boost_after_preserve: bool = False,
    ) -> None:
        v_min, v_max = float(v_min), float(v_max)
        delta_min, delta_max = float(delta_min), float(delta_max)
        increase_factor, decrease_factor = float(increase_factor), float(decrease_factor)
        _check_config(v_min, v_max, delta_min, delta_max, increase_factor, decrease_factor)
        value = 0.5 * (v_min + v_max) if initial is None else float(initial)
        if not (v_min <= value <= v_max):
            raise ValueError(
                f"initial must be within [v_min, v_max] = [{v_min!r}, {v_max!r}] (got {initial!r})"
            )
        delta = delta_max if initial_delta is None else float(initial_delta)
        _check_initial_delta(delta, delta_min, delta_max)

        self._v_min = v_min
        self._v_max = v_max
        self._delta_min = delta_min
        self._delta_max = delta_max
        self._increase_factor = increase_factor
        self._decrease_factor = decrease_factor
        self._boost_after_preserve = bool(boost_after_preserve)
        self._value = value
        self._delta = delta
        self._last_feedback: Feedback | None = None

    # -- configuration (read-only, named as the constructor arguments) -------
    @property
    def v_min(self) -> float:
        """Lower bound of the search space."""
        return self._v_min

    @property
    def v_max(self) -> float:
        """Upper bound of the search space."""
        return self._v_max

    @property
    def delta_min(self) -> float:
        """Smallest step Δ_min (the precision)."""
        return self._delta_min

    @property
    def delta_max(self) -> float:
        """Largest step Δ_max."""
        return self._delta_max

    @property
    def increase_factor(self) -> float:
        """λ_inc, step growth on a repeated direction."""
        return self._increase_factor

    @property
    def decrease_factor(self) -> float:
        """λ_dec, step shrink on a reversal or a PRESERVE."""
        return self._decrease_factor

    @property
    def boost_after_preserve(self) -> bool:
        """Whether a direction right after PRESERVE multiplies Δ by λ_inc."""
        return self._boost_after_preserve

    # -- state ----------------------------------------------------------------
    @property
    def value(self) -> float:
        """Current proposed value v_t (``avt.getValue()`` in Algorithm 1)."""
        return self._value

    @property
    def delta(self) -> float:
        """Current step Δ_t, in [delta_min, delta_max]."""
        return self._delta

    @property
    def last_feedback(self) -> Feedback | None:
        """Feedback given at the previous :meth:`adjust`, or None before the first."""
        return self._last_feedback

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(v_min={self._v_min!r}, v_max={self._v_max!r}, "
            f"delta_min={self._delta_min!r}, delta_max={self._delta_max!r}, "
            f"value={self._value!r}, delta={self._delta!r}, "
            f"last_feedback={self._last_feedback!r})"
        )

    def adjust(self, feedback: Feedback) -> float:
        """Apply one feedback: update Δ, then move v by it (paper §4.2).

        Parameters
        ----------
        feedback : Feedback
            INCREASE if the target seems above v, DECREASE if below, PRESERVE
            if v is good. Plain ints -1, 0, 1 are accepted.

        Returns
        -------
        float
            The new value v.

        Raises
        ------
        ValueError
            If ``feedback`` is not -1, 0 or 1.
        """
        try:
            f = Feedback(feedback)
        except ValueError:
            raise ValueError(
                f"feedback must be a Feedback (-1, 0 or 1) (got {feedback!r})"
            ) from None
        p = self._last_feedback
        delta = self._delta
        if f is Feedback.PRESERVE:
            delta = delta / self._decrease_factor
        elif p is None:
            pass
        elif p is Feedback.PRESERVE:
            if self._boost_after_preserve:
                delta = delta * self._increase_factor
        elif p is f:
            delta = delta * self._increase_factor
        else:
            delta = delta / self._decrease_factor
        delta = min(max(delta, self._delta_min), self._delta_max)
        self._delta = delta
        if f is not Feedback.PRESERVE:
            # Δ is updated first, then v moves by the new Δ (NOTES.md value rule).
            self._value = min(max(self._value + int(f) * delta, self._v_min), self._v_max)
        self._last_feedback = f
        return self._value

    def track(self, measurement: float, tolerance: float = 0.0) -> float:
        """One step of Algorithm 1 on a new measurement of the target.

        ``error = value − measurement``; ``error < −tolerance`` gives INCREASE,
        ``error > tolerance`` gives DECREASE, anything else PRESERVE; then
        :meth:`adjust`.

        Parameters
        ----------
        measurement : float
            New estimate of the target (e.g. a measured range, m). NaN means
            "no measurement this step" and leaves the tracker untouched (the
            simulator never feeds NaN to :func:`avt_update`: a dropped reading is
            no reading).
        tolerance : float, default 0.0
            Half-width of the PRESERVE band, >= 0, units of the value. The
            paper's Algorithm 1 is ``tolerance = 0``; with noisy data an error of
            exactly zero does not happen, so PRESERVE needs a band (NOTES.md).

        Returns
        -------
        float
            The new value v.

        Raises
        ------
        ValueError
            If ``tolerance`` is negative or not finite.
        """
        _check_tolerance(tolerance)
        if math.isnan(measurement):
            return self._value
        error = self._value - measurement
        if error < -tolerance:
            return self.adjust(Feedback.INCREASE)
        if error > tolerance:
            return self.adjust(Feedback.DECREASE)
        return self.adjust(Feedback.PRESERVE)


# ---------------------------------------------------------------------------
# The compiled kernels
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class AVTParams:
    """Parameters shared by every AVT channel of a run.

    Attributes
    ----------
    v_min, v_max : float
        Search space of the value (units of the tracked quantity), finite,
        ``v_min < v_max``.
    delta_min, delta_max : float
        Step bounds, ``0 < delta_min < delta_max``. Δ_min is the precision; keep
        it well below the measurement noise (NOTES.md).
    increase_factor : float, default 2.0
        λ_inc > 1.
    decrease_factor : float, default 3.0
        λ_dec > 1.
    boost_after_preserve : bool, default False
        Multiply Δ by λ_inc on a direction right after PRESERVE (reference
        library code) instead of keeping it (its documentation; NOTES.md).
    tolerance : float, default 0.0
        Half-width of the PRESERVE band of Algorithm 1, >= 0.

    Raises
    ------
    ValueError
        Exactly as :class:`AdaptiveValueTracker`, plus ``tolerance``.

    References
    ----------
    Seed paper §4.2 and Algorithm 1; NOTES.md "Adaptive Value Tracking".
    """

    v_min: float
    v_max: float
    delta_min: float
    delta_max: float
    increase_factor: float = DEFAULT_INCREASE_FACTOR
    decrease_factor: float = DEFAULT_DECREASE_FACTOR
    boost_after_preserve: bool = False
    tolerance: float = 0.0

    def __post_init__(self) -> None:
        # Coerce so that ints / numpy scalars behave exactly as in the scalar class.
        for name in (
            "v_min",
            "v_max",
            "delta_min",
            "delta_max",
            "increase_factor",
            "decrease_factor",
            "tolerance",
        ):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "boost_after_preserve", bool(self.boost_after_preserve))
        _check_config(
            self.v_min,
            self.v_max,
            self.delta_min,
            self.delta_max,
            self.increase_factor,
            self.decrease_factor,
        )
        _check_tolerance(self.tolerance)

    def record(self) -> AVTRecord:
        """These parameters as the :class:`AVTRecord` the compiled kernels take."""
        return AVTRecord(
            self.v_min, self.v_max, self.delta_min, self.delta_max, self.increase_factor,
            self.decrease_factor, self.boost_after_preserve, self.tolerance,
        )  # fmt: skip


class AVTRecord(NamedTuple):
    """:class:`AVTParams` for the compiled kernels (same names)."""

    v_min: float
    v_max: float
    delta_min: float
    delta_max: float
    increase_factor: float
    decrease_factor: float
    boost_after_preserve: bool
    tolerance: float


@kernel(inline="always")
def avt_feedback(value: float, measurement: float, tolerance: float) -> int:
    """Algorithm 1's feedback: INCREASE (+1) if v < m − tol, DECREASE (−1) if v > m + tol,
    else PRESERVE (0)."""
    err = value - measurement
    if err < -tolerance:
        return 1
    if err > tolerance:
        return -1
    return 0


@kernel(inline="always")
def avt_start(reading: float, ar: AVTRecord) -> tuple[float, float, int]:
    """A channel's state (v, Δ, p) after its first reading: v = the reading clamped to the
    search space, Δ = Δ_min, no feedback yet."""
    return min(max(reading, ar.v_min), ar.v_max), ar.delta_min, NO_FEEDBACK


@kernel(inline="always")
def avt_update(
    value: float, delta: float, last: int, reading: float, ar: AVTRecord
) -> tuple[float, float, int]:
    """One reading on an AVT channel (paper §4.2, Algorithm 1, with the step rule of the
    module docstring): returns the new (v, Δ, p)."""
    f = avt_feedback(value, reading, ar.tolerance)
    mul = 1.0
    div = 1.0
    if f == 0:
        div = ar.decrease_factor
    elif last == NO_FEEDBACK:
        pass
    elif last == 0:
        if ar.boost_after_preserve:
            mul = ar.increase_factor
    elif last == f:
        mul = ar.increase_factor
    else:
        div = ar.decrease_factor
    d = delta * mul / div
    d = min(max(d, ar.delta_min), ar.delta_max)
    v = value + f * d
    return min(max(v, ar.v_min), ar.v_max), d, f


# ---------------------------------------------------------------------------
# The AVT as a range filter of the simulator (estimator.kind = "avt")
# ---------------------------------------------------------------------------

#: Upper bound of the AVT's search space beyond the sensor's range, in noise σ.
V_MAX_NOISE_SIGMAS = 6.0


@dataclass(frozen=True)
class AVTFilterParams:
    """``[estimator.avt]``: the AVT of every range channel (paper §4.2, Algorithm 1).

    Attributes
    ----------
    delta_min : float > 0, m — the precision Δ_min (keep it well below the range noise).
    delta_max : float > Δ_min, m, or ``"auto"`` — the step bound Δ_max. ``"auto"``: at each
        reading, Δ_max = max(max_rate · Δt, 2 Δ_min), Δt the time since the channel's last
        reading — the most a range can change in that time. Derivation: r = ‖q_i − q_j‖, so
        ṙ = (q_i − q_j)ᵀ(q̇_i − q̇_j) / r and |ṙ| ≤ ‖q̇_i − q̇_j‖ ≤ ‖q̇_i‖ + ‖q̇_j‖ (Cauchy–
        Schwarz, triangle inequality); integrating, |r(t + Δt) − r(t)| ≤ (v_i + v_j) Δt. A
        tracker whose step can reach that bound can follow any feasible range; one whose
        Δ_max is smaller lags whenever the robots move faster than Δ_max / Δt (the
        libRSF log: 0.2 m between two readings of one anchor against the paper's 0.05 m).
    max_rate : float > 0, m/s — the bound on |ṙ| that ``"auto"`` uses: the sum of the two
        robots' top speeds (from a scenario file: 2 × ``robots.speed_max`` unless set; for a
        fixed anchor the robot's own top speed is enough).
    increase_factor, decrease_factor : float > 1 — λ_inc, λ_dec.
    boost_after_preserve : bool — the reference library's variant of the step rule.
    tolerance : float ≥ 0, m — |error| ≤ tolerance gives PRESERVE.
    """

    delta_min: Annotated[float, Gt(0)] = 0.001
    delta_max: Annotated[float, Gt(0)] | Literal["auto"] = 0.05
    max_rate: Annotated[float, Gt(0)] = 0.6
    increase_factor: Annotated[float, Gt(1)] = DEFAULT_INCREASE_FACTOR
    decrease_factor: Annotated[float, Gt(1)] = DEFAULT_DECREASE_FACTOR
    boost_after_preserve: bool = False
    tolerance: Annotated[float, Ge(0)] = 0.0

    @property
    def auto(self) -> bool:
        return self.delta_max == "auto"

    def tracker_params(self, sensors) -> AVTParams:
        """The AVTParams of a channel: values searched in [0, max_range + 6σ] (a range); with
        ``delta_max = "auto"`` Δ_max is that whole span (the kernel bounds each step)."""
        v_max = sensors.max_range + V_MAX_NOISE_SIGMAS * sensors.noise_std
        return AVTParams(
            v_min=0.0,
            v_max=v_max,
            delta_min=self.delta_min,
            delta_max=max(v_max, 2.0 * self.delta_min) if self.auto else self.delta_max,
            increase_factor=self.increase_factor,
            decrease_factor=self.decrease_factor,
            boost_after_preserve=self.boost_after_preserve,
            tolerance=self.tolerance,
        )

    def record(self, sensors) -> AVTFilterRecord:
        """The numbers the channel kernels read as ``p.avt``."""
        return AVTFilterRecord(*self.tracker_params(sensors).record(), self.auto,
                               float(self.max_rate))  # fmt: skip


class AVTFilterRecord(NamedTuple):
    """:class:`AVTFilterParams` for the channel kernels: the tracker's record, then "auto"."""

    v_min: float
    v_max: float
    delta_min: float
    delta_max: float
    increase_factor: float
    decrease_factor: float
    boost_after_preserve: bool
    tolerance: float
    auto_delta_max: bool
    max_rate: float  # m/s


@kernel(_nrt=False)
def avt_channel_start(s, reading: float, p) -> float:
    """A channel's first reading: state s = [v, Δ, p] from :func:`avt_start`; returns v."""
    v, d, f = avt_start(reading, p.avt)
    s[0] = v
    s[1] = d
    s[2] = f
    return v


@kernel(_nrt=False)
def avt_channel_update(s, reading: float, dt: float, p) -> float:
    """One more reading, ``dt`` after the channel's last: :func:`avt_update` on the channel's
    state (with ``delta_max = "auto"``: Δ_max = max(max_rate · dt, 2 Δ_min)); returns v."""
    a = p.avt
    if a.auto_delta_max:
        ar = AVTRecord(
            a.v_min, a.v_max, a.delta_min, max(a.max_rate * dt, 2.0 * a.delta_min),
            a.increase_factor, a.decrease_factor, a.boost_after_preserve, a.tolerance,
        )  # fmt: skip
        v, d, f = avt_update(s[0], s[1], int(s[2]), reading, ar)
    else:
        v, d, f = avt_update(s[0], s[1], int(s[2]), reading, a)
    s[0] = v
    s[1] = d
    s[2] = f
    return v


AVT = Estimator(
    name="avt",
    level="range",
    summary="Adaptive Value Tracker per range channel (paper §4.2, Algorithm 1)",
    section="avt",
    params=AVTFilterParams,
    record=lambda params, sensors: params.record(sensors),
    state_size=lambda params: 3,
    start=avt_channel_start,
    update=avt_channel_update,
)
