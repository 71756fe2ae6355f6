"""Adaptive Value Tracking (AVT): a sign-driven search for a moving scalar.

The paper (§4.2, Algorithm 1) runs one AVT per robot pair to smooth noisy range
measurements before multilateration. This module offers the tracker twice:

* :class:`AdaptiveValueTracker`, a plain scalar object. It is the reference
  implementation, written to read like the rule it implements, and it does not
  use the vectorised code.
* Pure functions over frozen state (:func:`avt_init`, :func:`avt_reset`,
  :func:`avt_feedback`, :func:`avt_adjust`, :func:`avt_track`) that advance
  every channel of an array at once (one channel per robot pair, e.g. shape
  ``(N, N)``). They give the same numbers, bit for bit, as a loop of scalar
  trackers; the tests check this.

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
import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_DECREASE_FACTOR",
    "DEFAULT_INCREASE_FACTOR",
    "NO_FEEDBACK",
    "AVTParams",
    "AVTState",
    "AdaptiveValueTracker",
    "Feedback",
    "avt_adjust",
    "avt_feedback",
    "avt_init",
    "avt_reset",
    "avt_track",
]

#: λ_inc of the reference library (NOTES.md): step growth on a repeated direction.
DEFAULT_INCREASE_FACTOR: float = 2.0
#: λ_dec of the reference library (NOTES.md): step shrink on a reversal or PRESERVE.
DEFAULT_DECREASE_FACTOR: float = 3.0
#: Code in :attr:`AVTState.last_feedback` meaning "no feedback yet". As a value in a
#: feedback array passed to :func:`avt_adjust` it means "no step on this channel".
NO_FEEDBACK: int = 2
_NO_FEEDBACK_I8 = np.int8(NO_FEEDBACK)


class Feedback(enum.IntEnum):
    """Feedback given to an AVT by its owner (paper §4.2: ↑, ↓, ≈).

    The integer values are the direction in which the value moves, and are the
    codes used by the vectorised functions.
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
            "no measurement this step" and leaves the tracker untouched, as the
            vectorised :func:`avt_track` does.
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
# Vectorised form: pure functions over frozen state
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class AVTParams:
    """Parameters shared by every channel of a vectorised AVT.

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

    # A cached_property, not a field: it stays out of dataclasses.fields() (and so out of any
    # TOML round trip) and is built once per parameter set, not once per time step.
    @functools.cached_property
    def _feedback_tables(self) -> tuple[np.ndarray, np.ndarray]:
        edges = np.array([-self.tolerance, np.nextafter(self.tolerance, np.inf), np.nan])
        bin_to_code = np.array(
            [Feedback.INCREASE, Feedback.PRESERVE, Feedback.DECREASE, NO_FEEDBACK], dtype=np.int8
        )
        for table in (edges, bin_to_code):
            table.flags.writeable = False
        return edges, bin_to_code

    @functools.cached_property
    def _step_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return _build_step_tables(
            self.increase_factor, self.decrease_factor, self.boost_after_preserve
        )


# eq=False: a generated __eq__ would compare arrays and raise on truth value.
@dataclass(frozen=True, eq=False)
class AVTState:
    """State of a bank of AVT channels, all of one shape ``S``.

    Attributes
    ----------
    value : numpy.ndarray, shape S, float64
        Proposed values v (units of the tracked quantity, e.g. m).
    delta : numpy.ndarray, shape S, float64
        Current steps Δ, in [delta_min, delta_max].
    last_feedback : numpy.ndarray, shape S, int8
        Previous feedback per channel: -1, 0, 1 (:class:`Feedback`) or
        :data:`NO_FEEDBACK` before the first.
    """

    value: np.ndarray
    delta: np.ndarray
    last_feedback: np.ndarray


def _resolve_initial_delta(params: AVTParams, initial_delta: float | None) -> float:
    if initial_delta is None:
        return params.delta_max
    initial_delta = float(initial_delta)
    _check_initial_delta(initial_delta, params.delta_min, params.delta_max)
    return initial_delta


def avt_init(
    params: AVTParams, initial: np.ndarray, initial_delta: float | None = None
) -> AVTState:
    """Start a bank of AVT channels.

    Parameters
    ----------
    params : AVTParams
    initial : array_like, shape S
        Starting values, each within [v_min, v_max] (units of the value).
        Use ``np.full(S, (v_min + v_max) / 2)`` for the scalar class's default.
    initial_delta : float, optional
        Starting step of every channel, within [delta_min, delta_max].
        Default ``delta_max``.

    Returns
    -------
    AVTState
        Fresh arrays of shape S; ``last_feedback`` is :data:`NO_FEEDBACK`.

    Raises
    ------
    ValueError
        If a value of ``initial`` is outside [v_min, v_max] (or NaN), or
        ``initial_delta`` is outside [delta_min, delta_max].

    References
    ----------
    NOTES.md "Adaptive Value Tracking" (state and defaults).
    """
    value = np.array(initial, dtype=np.float64)  # copy: never alias the caller's array
    # Written as `not (ok)` so that NaN counts as outside.
    bad = ~((value >= params.v_min) & (value <= params.v_max))
    if bad.any():
        raise ValueError(
            f"initial must be within [v_min, v_max] = [{params.v_min!r}, {params.v_max!r}] "
            f"(got {np.count_nonzero(bad)} value(s) outside or NaN, e.g. {value[bad].flat[0]!r})"
        )
    delta0 = _resolve_initial_delta(params, initial_delta)
    return AVTState(
        value=value,
        delta=np.full(value.shape, delta0, dtype=np.float64),
        last_feedback=np.full(value.shape, NO_FEEDBACK, dtype=np.int8),
    )


def avt_reset(
    params: AVTParams,
    state: AVTState,
    mask: np.ndarray,
    values: np.ndarray,
    initial_delta: float | None = None,
) -> AVTState:
    """Restart the channels selected by ``mask``; leave the others unchanged.

    Used when a pair's tracker must start over (e.g. a robot loses GPS and its
    range trackers are seeded from the current measurement).

    Parameters
    ----------
    params : AVTParams
    state : AVTState
        Current state, shape S.
    mask : array_like of bool, broadcastable to S
        Channels to restart.
    values : array_like, broadcastable to S
        New starting values; clamped into [v_min, v_max]. Only the entries
        where ``mask`` is True are used and they must not be NaN.
    initial_delta : float, optional
        Step of the restarted channels, within [delta_min, delta_max].
        Default ``delta_max``.

    Returns
    -------
    AVTState
        New state, shape S. Restarted channels have ``last_feedback ==
        NO_FEEDBACK``. If ``mask`` selects nothing, ``state`` itself is
        returned (states are never mutated, so sharing is safe).

    Raises
    ------
    ValueError
        If a selected value is NaN, ``initial_delta`` is out of range, or a
        shape does not broadcast to S.

    References
    ----------
    NOTES.md "Adaptive Value Tracking" (state and defaults).
    """
    shape = state.value.shape
    delta0 = _resolve_initial_delta(params, initial_delta)
    mask = np.asarray(mask, dtype=bool)
    _check_broadcast("mask", mask.shape, shape)
    if not mask.any():  # the usual per-step case: nothing to restart
        return state
    values = np.asarray(values, dtype=np.float64)
    _check_broadcast("values", values.shape, shape)
    if (mask & np.isnan(values)).any():
        raise ValueError("values must not be NaN where mask is True")
    start = np.minimum(np.maximum(values, params.v_min), params.v_max)
    return AVTState(
        value=np.where(mask, start, state.value),
        delta=np.where(mask, delta0, state.delta),
        last_feedback=np.where(mask, _NO_FEEDBACK_I8, state.last_feedback),
    )


def avt_feedback(params: AVTParams, value: np.ndarray, measurement: np.ndarray) -> np.ndarray:
    """Feedback of Algorithm 1 for every channel.

    ``error = value − measurement``; ``error < −tol`` → INCREASE (+1),
    ``error > tol`` → DECREASE (−1), otherwise PRESERVE (0), with
    ``tol = params.tolerance``.

    Parameters
    ----------
    params : AVTParams
    value : array_like, shape S
        Current proposed values (e.g. ``state.value``).
    measurement : array_like, broadcastable with ``value``
        New measurements of the targets; NaN means "no measurement".

    Returns
    -------
    numpy.ndarray, int8, the broadcast shape of the inputs
        Feedback codes -1, 0, 1; :data:`NO_FEEDBACK` where the measurement is
        NaN, which :func:`avt_adjust` treats as "no step" (a NaN must not shrink
        the step as a PRESERVE would).

    References
    ----------
    Seed paper Algorithm 1; NOTES.md (tolerance band).
    """
    # Bin the error against the band: edges [-tol, next float above tol, NaN] with
    # side="right" give bin 0 iff error < -tol, 1 iff -tol <= error <= tol, 2 iff
    # error > tol (±inf included), and 3 iff error is NaN (searchsorted orders NaN last).
    edges, bin_to_code = params._feedback_tables
    return bin_to_code[edges.searchsorted(np.subtract(value, measurement), side="right")]


def _build_step_tables(
    increase_factor: float, decrease_factor: float, boost_after_preserve: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Tabulate the step rule over every (feedback f, previous feedback p) pair.

    Entry ``4 * f + p`` (Python's negative indices wrap, so the 16 pairs of
    f, p ∈ {-1, 0, 1, NO_FEEDBACK} land on 16 distinct slots of a length-16
    table) holds: the multiplier and divisor of Δ, the direction v moves in, and
    the new previous feedback. ``f == NO_FEEDBACK`` is the identity step.
    Multiplier and divisor are kept apart so that Δ·λ_inc and Δ/λ_dec are
    computed exactly as the scalar class computes them (Δ·(1/λ_dec) can differ
    from Δ/λ_dec in the last bit).
    """
    mul = np.ones(16)
    div = np.ones(16)
    move = np.zeros(16)
    last = np.zeros(16, dtype=np.int8)
    codes = (-1, 0, 1, NO_FEEDBACK)
    for f in codes:
        for p in codes:
            i = 4 * f + p
            if f == NO_FEEDBACK:
                last[i] = p
                continue
            last[i] = f
            move[i] = f
            if f == 0:
                div[i] = decrease_factor
            elif p == NO_FEEDBACK:
                pass
            elif p == 0:
                if boost_after_preserve:
                    mul[i] = increase_factor
            elif p == f:
                mul[i] = increase_factor
            else:
                div[i] = decrease_factor
    for table in (mul, div, move, last):
        table.flags.writeable = False
    return mul, div, move, last


def _check_broadcast(name: str, shape: tuple[int, ...], target: tuple[int, ...]) -> None:
    if shape == target:  # the per-step case: skip the slower general check
        return
    try:
        ok = np.broadcast_shapes(shape, target) == target
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"{name} must be broadcastable to the state shape {target} (got {shape})")


def _adjust(
    params: AVTParams, state: AVTState, f: np.ndarray, active: np.ndarray | None
) -> AVTState:
    # The unchecked kernel shared by avt_adjust and avt_track: f holds valid int8 codes.
    if active is not None:
        # An inactive channel is one with no feedback: its table row is the identity.
        f = np.where(active, f, _NO_FEEDBACK_I8)
    mul, div, move, last = params._step_tables
    # intp index: fancy indexing with int8 would convert it once per table.
    i = (4 * f + state.last_feedback).astype(np.intp)
    # Δ first (step rule), then v by the new Δ (value rule); both clamped. Identity rows
    # give Δ·1/1 and v + 0·Δ, which leave an in-range state bit-for-bit unchanged.
    delta = state.delta * mul[i] / div[i]
    delta = np.minimum(np.maximum(delta, params.delta_min), params.delta_max)
    value = state.value + move[i] * delta
    value = np.minimum(np.maximum(value, params.v_min), params.v_max)
    return AVTState(value=value, delta=delta, last_feedback=last[i])


def avt_adjust(
    params: AVTParams,
    state: AVTState,
    feedback: np.ndarray,
    active: np.ndarray | None = None,
) -> AVTState:
    """Apply one feedback per channel: update Δ, then move v (paper §4.2).

    Same numbers as :meth:`AdaptiveValueTracker.adjust` on each channel.

    Parameters
    ----------
    params : AVTParams
    state : AVTState
        Current state, shape S. Not modified.
    feedback : array_like of int, broadcastable to S
        Codes -1 (DECREASE), 0 (PRESERVE), 1 (INCREASE), or :data:`NO_FEEDBACK`
        for "no step on this channel" (as :func:`avt_feedback` gives for NaN).
    active : array_like of bool, broadcastable to S, optional
        Channels to update; the others (and those with ``NO_FEEDBACK``) keep
        their state exactly. Default: all.

    Returns
    -------
    AVTState
        New state, shape S (new arrays).

    Raises
    ------
    ValueError
        If ``feedback`` is not an integer array of valid codes, or a shape does
        not broadcast to S.

    References
    ----------
    Seed paper §4.2; NOTES.md "Adaptive Value Tracking" (step and value rules).
    """
    f = np.asarray(feedback)
    shape = state.value.shape
    if f.dtype.kind not in "iub" or (f.size and (f.min() < -1 or f.max() > NO_FEEDBACK)):
        raise ValueError(
            f"feedback must hold integer codes -1, 0, 1 or NO_FEEDBACK={NO_FEEDBACK} "
            f"(got dtype {f.dtype} with values {np.unique(f)[:8]})"
        )
    _check_broadcast("feedback", f.shape, shape)
    if active is not None:
        active = np.asarray(active, dtype=bool)
        _check_broadcast("active", active.shape, shape)
    # The result has shape S even for a smaller feedback: state.last_feedback enters every array.
    return _adjust(params, state, f.astype(np.int8, copy=False), active)


def avt_track(
    params: AVTParams,
    state: AVTState,
    measurement: np.ndarray,
    active: np.ndarray | None = None,
) -> AVTState:
    """One step of Algorithm 1 on every active channel.

    Equivalent to ``avt_adjust(params, state, avt_feedback(params,
    state.value, measurement), active)`` and to
    :meth:`AdaptiveValueTracker.track` with ``params.tolerance`` on each
    channel.

    Parameters
    ----------
    params : AVTParams
    state : AVTState
        Current state, shape S. Not modified.
    measurement : array_like, broadcastable to S
        New measurement of each channel's target (e.g. ranges, m). NaN means
        "no measurement": that channel keeps its state.
    active : array_like of bool, broadcastable to S, optional
        Channels to update; default all (NaN measurements are still skipped).

    Returns
    -------
    AVTState
        New state, shape S.

    Raises
    ------
    ValueError
        If a shape does not broadcast to S.

    References
    ----------
    Seed paper §4.2 and Algorithm 1; NOTES.md "Adaptive Value Tracking".
    """
    shape = state.value.shape
    _check_broadcast("measurement", np.shape(measurement), shape)
    if active is not None:
        _check_broadcast("active", np.shape(active), shape)
    return _adjust(params, state, avt_feedback(params, state.value, measurement), active)
