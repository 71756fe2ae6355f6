"""``avtflock fit-sensor``: the simulator's sensor model estimated from a log with ground truth.

:func:`fit_sensor` estimates, from the part of a :class:`~avtflock.io.rangelog.RangeLog`
within a time window, the parameters of ``[sensors.range]``
(:class:`~avtflock.sensing.ranging.RangeSensorParams`) and ``[sensors.odometry]``
(:class:`~avtflock.sensing.ranging.OdometryParams`), and a calibration of the odometry
(scale of v and ω, so the left/right convention and wheel base of a differential drive);
:func:`toml_block` writes them as a block ready to paste into a scenario. Pure functions:
no I/O, no printing. Every estimate comes with the number of samples it rests on
(:attr:`SensorFit.n`); an estimate without enough data is NaN, with a note.

Range model (the simulator's, :class:`RangeSensorParams`): a reading of link {i, j} is
``d + σ ε + b_ij + e`` — the residual ``r = z − ‖truth − peer‖`` (peer: a fixed anchor, or
the peer robot's truth) is the link's bias plus noise plus a positive outlier excess.

- ``bias_mean`` / ``bias_std``: the median residual of each link (i → j and j → i are one
  link, as in the simulator), their mean and their spread (sample std, less the part the
  per-link medians' own sampling error explains; 0 with one link).
- ``noise_std``: 1.4826 × the MAD of the residuals less their link's bias (robust σ̂).
- ``noise``/``dof``: the tails are judged on the *negative* de-biased residuals only
  (outliers are positive), mirrored to a symmetric sample cut at 8 σ̂: its excess kurtosis κ,
  when significant (κ > 2 √(24 / n)), gives "student-t" with ν = 4 + 6/κ clipped to
  [2.5, 30]; else "gaussian".
- ``outlier_prob`` / ``outlier_mean``: the positive residuals beyond 3 σ̂, less as many as
  the noise's own (mirrored negative) tail holds, are outliers seen; their excess over 3 σ̂
  has an exponential's mean μ̂ (memoryless), and an Exponential(μ̂) excess exceeds 3 σ̂ with
  probability exp(−3 σ̂ / μ̂), so ``outlier_prob`` = seen fraction × exp(3 σ̂ / μ̂).
- ``resolution``: the smallest gap between distinct readings, when every reading is a
  multiple of it (within 10⁻⁶ of its size) and it is ≥ 0.1 mm; else 0.
- ``rate_hz``: 1 / the median interval between two epochs (time stamps) with readings of one
  robot (any peer), the median over robots; ``schedule``: "round-robin" when ≥ 95 % of a
  robot's epochs carry one reading and ≥ 90 % of consecutive readings change peer, else
  "all" (one verdict for the log: the majority of robots, ties "all").

Odometry (robots with odometry and truth): over each interval between two truth samples,
the mean of the odometry (zero-order hold of each reading, either over the interval that
follows its time stamp — "forward" — or the one that precedes it — "backward"; the one that
fits better is used and named) against the truth's motion over the same interval: the
speed along the heading, and the turn rate. The heading is the truth's when it is known,
else the direction of motion where the truth moves faster than a threshold (a quarter of
its 90th-percentile speed), unwrapped; the turn rate is then the change of that direction
between two successive intervals over the time between their midpoints (and the odometry
is averaged over that span). Least squares in the simulator's direction, measured ≈
f(true) + noise (the truth is the exact one in a simulated log): v_odo ≈ a · v_true (one
scale per robot, through 0) and ω_odo ≈ c · ω_true + β (all robots). Reported: ``v_scale``
= 1/a and ``omega_scale`` k = 1/c (true ≈ scale × measured: k < 0 means left and right look
swapped; with a printed wheel base w, the effective one is w / |k|), ``omega_bias`` = β (the
simulator's: added to the measured turn rate), ``v_noise_std`` / ``omega_noise_std``: the
residual σ of those fits, ``scale_std``: the spread of the per-robot a's (0 with one robot).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from avtflock.experiments.replay import link_residuals
from avtflock.io.rangelog import RangeLog

__all__ = ["LinkFit", "SensorFit", "fit_sensor", "toml_block", "RANGE_KEYS", "ODOMETRY_KEYS"]

#: Robust σ from the MAD of a Gaussian.
MAD_SIGMA = 1.4826
#: Residuals beyond this many robust σ on the positive side are outlier candidates.
OUTLIER_SIGMAS = 3.0
#: The tails' kurtosis is measured on residuals within this many robust σ.
TAIL_CUT_SIGMAS = 8.0
DOF_RANGE = (2.5, 30.0)
#: Fewest residuals for the noise σ, and for the tail / outlier estimates.
MIN_RESIDUALS = 10
MIN_TAIL = 50
MIN_ODOMETRY = 10
#: ``[sensors.range]`` and ``[sensors.odometry]`` keys the block sets, in this order.
RANGE_KEYS = (
    "noise_std",
    "bias_mean",
    "bias_std",
    "noise",
    "dof",
    "outlier_prob",
    "outlier_mean",
    "resolution",
    "rate_hz",
    "schedule",
)
ODOMETRY_KEYS = ("v_noise_std", "omega_noise_std", "scale_std", "omega_bias")


@dataclass(frozen=True)
class LinkFit:
    """One link's residuals: ``key`` "robot->peer" (or "a<->b" for both directions)."""

    key: str
    n: int
    bias: float  # median residual, m
    sigma: float  # robust σ of the residuals about it, m


@dataclass(frozen=True)
class SensorFit:
    """The estimates of :func:`fit_sensor` (NaN: not enough data, see ``notes``); ``n`` maps
    each estimate's name to the number of samples it rests on."""

    source: str
    t_from: float  # the window asked for
    t_to: float
    t_first: float  # the span of the data used (NaN: none)
    t_last: float
    noise_std: float
    bias_mean: float
    bias_std: float
    noise: str
    dof: float
    kurtosis: float  # excess kurtosis of the mirrored negative side (NaN: too few)
    outlier_prob: float
    outlier_mean: float
    resolution: float
    rate_hz: float
    schedule: str
    links: tuple[LinkFit, ...]
    range_mle: bool  # σ, outliers and the biases' offset refined by maximum likelihood
    v_scale: float
    omega_scale: float
    omega_bias: float
    v_noise_std: float
    omega_noise_std: float
    scale_std: float
    omega_corr: float  # correlation of measured and true turn rates
    odometry_hold: str  # "forward", "backward" or "" (no odometry fit)
    wheel_base: float  # as printed (log.meta["wheel_base"]); NaN: none
    wheel_base_effective: float
    swapped: bool | None  # left/right look swapped (k < 0); None: no verdict
    n: Mapping[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", MappingProxyType(dict(self.n)))
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "notes", tuple(self.notes))

    def as_dict(self) -> dict[str, Any]:
        """Plain values (for JSON): links as dicts, ``n`` as a dict."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "links":
                value = [vars(link).copy() for link in value]
            elif f.name == "n":
                value = dict(value)
            elif f.name == "notes":
                value = list(value)
            out[f.name] = value
        return out


# --------------------------------------------------------------------------------------------
# range


def _robust_sigma(r: np.ndarray) -> float:
    if r.size == 0:
        return math.nan
    return MAD_SIGMA * float(np.median(np.abs(r - np.median(r))))


def _resolution(values: np.ndarray) -> float:
    """The quantum every value is a multiple of, when there is an obvious one; else 0."""
    u = np.unique(values)
    if u.size < 3:
        return 0.0
    q = float(np.diff(u).min())
    if not q >= 1e-4:
        return 0.0
    k = values / q
    if np.max(np.abs(k - np.rint(k))) > 1e-6 * max(1.0, float(np.max(k)) * 1e-3):
        return 0.0
    return float(f"{q:.10g}")


def _rate_and_schedule(
    t: np.ndarray, robot: np.ndarray, peer: np.ndarray, notes: list[str]
) -> tuple[float, str, int]:
    rates, verdicts, n_used = [], [], 0
    for rid in np.unique(robot):
        sel = robot == rid
        o = np.lexsort((peer[sel], t[sel]))
        tr, pr = t[sel][o], peer[sel][o]
        epochs, counts = np.unique(tr, return_counts=True)
        if epochs.size < 3:
            continue
        n_used += int(epochs.size)
        rates.append(1.0 / float(np.median(np.diff(epochs))))
        single = float(np.mean(counts == 1))
        changes = float(np.mean(pr[1:] != pr[:-1])) if pr.size > 1 else 0.0
        cycles = np.unique(pr).size >= 2 and changes >= 0.9
        verdicts.append(single >= 0.95 and cycles)
    if not rates:
        notes.append("rate_hz, schedule: fewer than 3 ranging epochs per robot")
        return math.nan, "all", 0
    rate = float(np.median(rates))
    rate = float(f"{rate:.6g}")
    schedule = "round-robin" if sum(verdicts) > len(verdicts) / 2 else "all"
    return rate, schedule, n_used


def _emg_tail(c: float, sigma: float, mu: float) -> float:
    """P(σ ε + e > c), ε standard normal, e ~ Exponential(μ) (an outlier's reading)."""
    from scipy.special import log_ndtr, ndtr

    log_exp = sigma * sigma / (2 * mu * mu) - c / mu + float(log_ndtr(c / sigma - sigma / mu))
    return float(1.0 - ndtr(c / sigma) + math.exp(log_exp))


def _mixture_mle(
    e: np.ndarray, sigma: float, p: float, mu: float
) -> tuple[float, float, float, float] | None:
    """Maximum likelihood of the simulator's model on the de-biased residuals: N(s, σ²) with
    probability 1 − p, N(s, σ²) + Exponential(μ) with p (s: what the per-link medians left);
    (σ, p, μ, s), or None when it does not converge."""
    from scipy.optimize import minimize
    from scipy.special import expit, log_ndtr, logsumexp

    def nll(x: np.ndarray) -> float:
        s, sg, pp, m = x[0], math.exp(x[1]), float(expit(x[2])), math.exp(x[3])
        z = (e - s) / sg
        core = math.log1p(-pp) - 0.5 * z * z - math.log(sg * math.sqrt(2 * math.pi))
        tail = math.log(pp) - math.log(m) + sg * sg / (2 * m * m) - (e - s) / m
        tail = tail + log_ndtr(z - sg / m)
        return -float(np.sum(logsumexp(np.stack([core, tail]), axis=0)))

    p0 = min(max(p, 1e-3), 0.5)
    x0 = np.array([0.0, math.log(sigma), math.log(p0 / (1 - p0)), math.log(mu)])
    try:
        res = minimize(nll, x0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-6,
                                                               "maxiter": 4000})  # fmt: skip
    except (ValueError, FloatingPointError):
        return None
    if not res.success or not np.all(np.isfinite(res.x)):
        return None
    s, sg, pp, m = res.x[0], math.exp(res.x[1]), float(expit(res.x[2])), math.exp(res.x[3])
    return sg, min(pp, 0.99), m, float(s)


def _fit_range(log: RangeLog, t_from: float, t_to: float, notes: list[str]) -> dict[str, Any]:
    res = link_residuals(log)
    robots = set(int(r) for r in log.robots)
    groups: dict[str, list[np.ndarray]] = {}
    for key, d in res.items():
        a, b = (int(x) for x in key.split("->"))
        inside = (d["t"] >= t_from) & (d["t"] <= t_to)
        if not inside.any():
            continue
        # i → j and j → i share one bias in the simulator: one link
        both = b in robots and f"{b}->{a}" in res
        name = f"{min(a, b)}<->{max(a, b)}" if both else key
        groups.setdefault(name, []).append(d["residual"][inside])
    links: list[LinkFit] = []
    debiased: list[np.ndarray] = []
    for name in sorted(groups):
        r = np.concatenate(groups[name])
        med = float(np.median(r))
        links.append(LinkFit(name, int(r.size), med, _robust_sigma(r)))
        debiased.append(r - med)
    out: dict[str, Any] = {"links": tuple(links), "n": {}, "range_mle": False}
    e = np.concatenate(debiased) if debiased else np.empty(0)
    n_res = int(e.size)
    out["n"].update(noise_std=n_res, bias_mean=len(links), bias_std=len(links))
    if not links:
        notes.append("range: no residuals in the window (no ranges, or no truth at their times)")
    biases = np.array([lk.bias for lk in links])
    out["bias_mean"] = float(biases.mean()) if biases.size else math.nan
    sigma = _robust_sigma(e) if n_res >= MIN_RESIDUALS else math.nan
    if links and n_res < MIN_RESIDUALS:
        notes.append(f"noise_std: {n_res} residuals, at least {MIN_RESIDUALS} needed")
    out["noise_std"] = sigma
    if biases.size >= 2:
        # the per-link medians' own sampling error (1.2533 σ / √n each) is not link spread
        se2 = np.array([(1.2533 * sigma) ** 2 / lk.n for lk in links]) if sigma == sigma else 0.0
        spread = float(np.var(biases, ddof=1) - np.mean(se2))
        out["bias_std"] = math.sqrt(max(spread, 0.0))
    else:
        out["bias_std"] = 0.0 if biases.size == 1 else math.nan
    # tails: the negative side, mirrored (outliers are positive)
    out.update(noise="gaussian", dof=math.nan, kurtosis=math.nan)
    out.update(outlier_prob=math.nan, outlier_mean=math.nan)
    if n_res >= MIN_TAIL and sigma > 0:
        neg = e[(e < 0) & (e >= -TAIL_CUT_SIGMAS * sigma)]
        sym = np.concatenate([neg, -neg])
        out["n"]["dof"] = int(sym.size)
        if sym.size >= MIN_TAIL:
            m2 = float(np.mean(sym**2))
            kappa = float(np.mean(sym**4)) / (m2 * m2) - 3.0
            out["kurtosis"] = kappa
            if kappa > 2.0 * math.sqrt(24.0 / sym.size):
                out["noise"] = "student-t"
                out["dof"] = float(np.clip(4.0 + 6.0 / kappa, *DOF_RANGE))
        cut = OUTLIER_SIGMAS * sigma
        pos = e[e > cut]
        mirror = -e[e < -cut]  # the noise's own tail, as the negative side shows it
        seen = max(pos.size - mirror.size, 0)
        out["n"]["outlier_prob"] = n_res
        out["n"]["outlier_mean"] = int(pos.size)
        if seen == 0:
            out["outlier_prob"] = 0.0
        else:
            mu = max((float(np.sum(pos - cut)) - float(np.sum(mirror - cut))) / seen, 1e-6)
            beyond = _emg_tail(cut, sigma, mu)
            out["outlier_mean"] = mu
            out["outlier_prob"] = float(min(seen / n_res / beyond, 0.99))
            if out["noise"] == "gaussian":
                mle = _mixture_mle(e, sigma, out["outlier_prob"], mu)
                if mle is not None:
                    sigma, p, mu, shift = mle
                    out.update(noise_std=sigma, outlier_prob=p, outlier_mean=mu)
                    out["links"] = tuple(
                        LinkFit(lk.key, lk.n, lk.bias - shift, lk.sigma) for lk in links
                    )
                    out["bias_mean"] -= shift
                    out["range_mle"] = True
        if seen and pos.size < 5:
            notes.append(f"outlier_mean: rests on {pos.size} residuals only")
    elif links:
        notes.append(f"noise, dof, outliers: {n_res} residuals, at least {MIN_TAIL} needed")
    window = (log.ranges_t >= t_from) & (log.ranges_t <= t_to)
    out["resolution"] = _resolution(log.ranges_value[window]) if window.any() else math.nan
    out["n"]["resolution"] = int(np.count_nonzero(window))
    rate, schedule, n_ep = _rate_and_schedule(
        log.ranges_t[window], log.ranges_robot[window], log.ranges_peer[window], notes
    )
    out.update(rate_hz=rate, schedule=schedule)
    out["n"].update(rate_hz=n_ep, schedule=n_ep)
    return out


# --------------------------------------------------------------------------------------------
# odometry


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _hold_integral(t: np.ndarray, values: np.ndarray, hold: str):
    """Knots and the cumulative integral of the piecewise-constant odometry signal: each
    reading held over the interval after (``forward``) or before (``backward``) its time."""
    step = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if hold == "forward":
        knots = np.append(t, t[-1] + step)
    else:
        knots = np.insert(t, 0, t[0] - step)
    widths = np.diff(knots)
    cum = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values * widths[:, None], 0)])
    return knots, cum


def _mean_over(knots: np.ndarray, cum: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean of the held signal over each [a, b] (NaN where it leaves the knots' span)."""
    out = np.full((a.size, cum.shape[1]), np.nan)
    ok = (a >= knots[0]) & (b <= knots[-1]) & (b > a)
    for c in range(cum.shape[1]):
        ca = np.interp(a[ok], knots, cum[:, c])
        cb = np.interp(b[ok], knots, cum[:, c])
        out[ok, c] = (cb - ca) / (b[ok] - a[ok])
    return out


def _truth_motion(tt: np.ndarray, xy: np.ndarray, th: np.ndarray):
    """Per truth interval: (a, b, v_true) and per turn-rate span: (a, b, ω_true); the speed is
    unsigned (NaN sign) when the heading is not known, signed later by the odometry."""
    dt = np.diff(tt)
    d = np.diff(xy, axis=0)
    known = np.isfinite(th[:-1]) & np.isfinite(th[1:])
    if known.all():
        dth = _wrap(np.diff(th))
        h = th[:-1] + dth / 2
        v = (d[:, 0] * np.cos(h) + d[:, 1] * np.sin(h)) / dt
        return (tt[:-1], tt[1:], v, True), (tt[:-1], tt[1:], dth / dt)
    speed = np.hypot(d[:, 0], d[:, 1]) / dt
    heading = np.arctan2(d[:, 1], d[:, 0])
    threshold = 0.25 * float(np.percentile(speed, 90)) if speed.size else 0.0
    moving = speed > max(threshold, 1e-9)
    mid = (tt[:-1] + tt[1:]) / 2
    pair = moving[:-1] & moving[1:]
    w = _wrap(np.diff(heading))[pair] / np.diff(mid)[pair]
    return (tt[:-1], tt[1:], speed, False), (mid[:-1][pair], mid[1:][pair], w)


def _odometry_samples(log: RangeLog, rid: int, t_from: float, t_to: float, hold: str):
    """(v_odo, v_true) and (ω_odo, ω_true) of one robot (empty arrays when it cannot)."""
    empty = (np.empty(0), np.empty(0))
    to = np.flatnonzero((log.odom_robot == rid) & (log.odom_t >= t_from) & (log.odom_t <= t_to))
    tr = np.flatnonzero((log.truth_robot == rid) & (log.truth_t >= t_from) & (log.truth_t <= t_to))
    if to.size < 2 or tr.size < 3:
        return empty, empty
    to = to[np.argsort(log.odom_t[to], kind="stable")]
    tr = tr[np.argsort(log.truth_t[tr], kind="stable")]
    tt = log.truth_t[tr]
    keep = np.append(True, np.diff(tt) > 0)
    tt, xy, th = tt[keep], log.truth_xy[tr][keep], log.truth_theta[tr][keep]
    if tt.size < 3:
        return empty, empty
    ot = log.odom_t[to]
    keep_o = np.append(True, np.diff(ot) > 0)
    odo = np.column_stack([log.odom_v[to], log.odom_omega[to]])[keep_o]
    knots, cum = _hold_integral(ot[keep_o], odo, hold)
    (va, vb, v_true, signed), (wa, wb, w_true) = _truth_motion(tt, xy, th)
    v_odo = _mean_over(knots, cum, va, vb)[:, 0]
    if not signed:
        v_true = np.where(v_odo < 0, -v_true, v_true)
    w_odo = _mean_over(knots, cum, wa, wb)[:, 1]
    ok_v = np.isfinite(v_odo) & np.isfinite(v_true)
    ok_w = np.isfinite(w_odo) & np.isfinite(w_true)
    return (v_odo[ok_v], v_true[ok_v]), (w_odo[ok_w], w_true[ok_w])


def _fit_odometry_hold(log: RangeLog, t_from: float, t_to: float, hold: str) -> dict[str, Any]:
    scales, v_res, w_odo, w_true, n_v = [], [], [], [], 0
    for rid in log.robots:
        (vo, vt), (wo, wt) = _odometry_samples(log, rid, t_from, t_to, hold)
        if vo.size >= MIN_ODOMETRY and float(vt @ vt) > 0:
            a = float(vo @ vt) / float(vt @ vt)
            scales.append(a)
            v_res.append(vo - a * vt)
            n_v += vo.size
        w_odo.append(wo)
        w_true.append(wt)
    wo, wt = np.concatenate(w_odo), np.concatenate(w_true)
    out: dict[str, Any] = {"scales": scales, "n_v": n_v, "n_w": int(wo.size), "hold": hold}
    if scales:
        r = np.concatenate(v_res)
        out["v_noise_std"] = float(np.sqrt(np.mean(r * r)))
        out["a"] = float(np.average(scales, weights=[x.size for x in v_res]))
    if wo.size >= MIN_ODOMETRY and np.std(wt) > 0:
        A = np.column_stack([wt, np.ones_like(wt)])
        (c, beta), *_ = np.linalg.lstsq(A, wo, rcond=None)
        r = wo - (c * wt + beta)
        out.update(c=float(c), beta=float(beta))
        out["omega_noise_std"] = float(np.sqrt(np.sum(r * r) / max(wo.size - 2, 1)))
        out["omega_corr"] = float(np.corrcoef(wo, wt)[0, 1]) if np.std(wo) > 0 else math.nan
    return out


def _fit_odometry(log: RangeLog, t_from: float, t_to: float, notes: list[str]) -> dict[str, Any]:
    nan = math.nan
    out: dict[str, Any] = dict(
        v_scale=nan, omega_scale=nan, omega_bias=nan, v_noise_std=nan, omega_noise_std=nan,
        scale_std=nan, omega_corr=nan, odometry_hold="", wheel_base=nan,
        wheel_base_effective=nan, swapped=None, n={},
    )  # fmt: skip
    wb = log.meta.get("wheel_base")
    if isinstance(wb, int | float) and not isinstance(wb, bool):
        out["wheel_base"] = float(wb)
    if log.odom_t.size == 0:
        notes.append("odometry: the log has none")
        return out
    fits = [_fit_odometry_hold(log, t_from, t_to, h) for h in ("forward", "backward")]
    usable = [f for f in fits if "a" in f or "c" in f]
    if not usable:
        notes.append(
            "odometry: too few odometry readings with truth in the window "
            f"(at least {MIN_ODOMETRY} intervals per robot)"
        )
        return out
    best = min(usable, key=_hold_score)
    out["odometry_hold"] = best["hold"]
    out["n"] = {
        "v_scale": best["n_v"],
        "v_noise_std": best["n_v"],
        "scale_std": len(best["scales"]),
    }
    if "a" in best:
        out["v_scale"] = 1.0 / best["a"] if best["a"] != 0 else nan
        out["v_noise_std"] = best["v_noise_std"]
        s = np.array(best["scales"])
        out["scale_std"] = float(np.std(s / s.mean(), ddof=1)) if s.size >= 2 else 0.0
    else:
        notes.append("v_scale: too few odometry intervals with truth")
    out["n"].update(omega_scale=best["n_w"], omega_bias=best["n_w"], omega_noise_std=best["n_w"])
    if "c" in best:
        c = best["c"]
        out["omega_scale"] = 1.0 / c if c != 0 else nan
        out["omega_bias"] = best["beta"]
        out["omega_noise_std"] = best["omega_noise_std"]
        out["omega_corr"] = best["omega_corr"]
        k = out["omega_scale"]
        if math.isfinite(k):
            out["swapped"] = bool(k < 0)
            if math.isfinite(out["wheel_base"]):
                out["wheel_base_effective"] = out["wheel_base"] / abs(k)
    else:
        notes.append("omega_scale: too few turn-rate samples (the truth barely moves or turns)")
    return out


def _hold_score(f: Mapping[str, Any]) -> float:
    """Unexplained variance share of the ω fit, plus that of the v fit (smaller: better)."""
    score = 0.0
    if "omega_corr" in f and math.isfinite(f["omega_corr"]):
        score += 1.0 - f["omega_corr"] ** 2
    if "a" in f:
        score += f["v_noise_std"] / max(abs(f["a"]), 1e-12)
    return score


# --------------------------------------------------------------------------------------------


def fit_sensor(log: RangeLog, t_from: float = -math.inf, t_to: float = math.inf) -> SensorFit:
    """Estimate the simulator's range and odometry parameters from the part of ``log`` within
    ``[t_from, t_to]`` s, against its ground truth (module docstring for the estimators).

    Raises ValueError when the log has no ground truth or the window is empty/reversed."""
    if not log.has_truth:
        raise ValueError(f"{log.source}: the log has no ground truth: fit-sensor needs it")
    if not t_from <= t_to:
        raise ValueError(f"the window [{t_from}, {t_to}] s is empty (from > to)")
    notes: list[str] = []
    rng = _fit_range(log, t_from, t_to, notes)
    odo = _fit_odometry(log, t_from, t_to, notes)
    times = np.concatenate([log.ranges_t, log.odom_t])
    times = times[(times >= t_from) & (times <= t_to)]
    if times.size == 0:
        notes.append(f"no range or odometry reading in [{t_from}, {t_to}] s")
    n = {**rng.pop("n"), **odo.pop("n")}
    return SensorFit(
        source=log.source,
        t_from=float(t_from),
        t_to=float(t_to),
        t_first=float(times.min()) if times.size else math.nan,
        t_last=float(times.max()) if times.size else math.nan,
        **rng,
        **odo,
        n=n,
        notes=tuple(notes),
    )


def _num(x: float, digits: int = 4) -> str:
    """A TOML float with ``digits`` significant digits."""
    if x == 0:
        return "0.0"
    text = f"{x:.{digits}g}"
    if "e" in text:
        mant, exp = text.split("e")
        if "." not in mant:
            mant += ".0"
        return f"{mant}e{int(exp)}"
    return text if "." in text else text + ".0"


def toml_block(fit: SensorFit, log_name: str | None = None) -> str:
    """A ``[sensors.range]`` / ``[sensors.odometry]`` block of ``fit`` to paste into a scenario:
    only keys :class:`~avtflock.sensing.ranging.RangeSensorParams` /
    :class:`~avtflock.sensing.ranging.OdometryParams` accept, estimates that are NaN left out
    (commented), values clipped into the ranges the simulator allows; the calibration (scales,
    wheel base) as comment lines."""
    name = log_name if log_name is not None else fit.source
    a, b = fit.t_first, fit.t_last
    span = f"t in [{a:.6g}, {b:.6g}] s" if math.isfinite(a) else "no data in the window"
    lines = [
        f"# fitted by avtflock fit-sensor on {name} ({span}; uses the log's ground truth)",
        "[sensors.range]",
    ]
    values: dict[str, Any] = {
        "noise_std": fit.noise_std,
        "bias_mean": fit.bias_mean,
        "bias_std": fit.bias_std,
        "noise": fit.noise,
        "dof": fit.dof if fit.noise == "student-t" else math.nan,
        "outlier_prob": fit.outlier_prob,
        "outlier_mean": fit.outlier_mean if fit.outlier_prob > 0 else math.nan,
        "resolution": fit.resolution,
        "rate_hz": fit.rate_hz,
        "schedule": fit.schedule,
    }
    limits = {
        "noise_std": (0.0, math.inf),
        "bias_std": (0.0, math.inf),
        "dof": (2.0 + 1e-3, math.inf),
        "outlier_prob": (0.0, 0.99),
        "outlier_mean": (1e-6, math.inf),
        "resolution": (0.0, math.inf),
        "rate_hz": (1e-9, math.inf),
    }
    for key in RANGE_KEYS:
        if key == "dof" and fit.noise != "student-t":
            lines.append("# dof: unused (gaussian noise)")
            continue
        lines.append(_toml_line(key, values[key], limits.get(key), fit.n.get(key)))
    lines.append("[sensors.odometry]")
    odo = {
        "v_noise_std": fit.v_noise_std,
        "omega_noise_std": fit.omega_noise_std,
        "scale_std": fit.scale_std,
        "omega_bias": fit.omega_bias,
    }
    for key in ODOMETRY_KEYS:
        bounds = None if key == "omega_bias" else (0.0, math.inf)
        lines.append(_toml_line(key, odo[key], bounds, fit.n.get(key)))
    lines.append(_calibration_comment(fit))
    if fit.links:
        shown = ", ".join(f"{lk.key} {lk.bias:+.3f}" for lk in fit.links)
        lines.append(f"# per-link range bias (m): {shown}")
    return "\n".join(lines) + "\n"


def _toml_line(key: str, value: Any, bounds: tuple[float, float] | None, n: int | None) -> str:
    count = f"  # n = {n}" if n is not None else ""
    if isinstance(value, str):
        return f'{key} = "{value}"{count}'
    if not math.isfinite(value):
        return f"# {key}: not estimated (too little data)"
    if bounds is not None:
        value = min(max(value, bounds[0]), bounds[1])
    if key == "rate_hz":
        return f"{key} = {_num(value, 6)}{count}"
    return f"{key} = {_num(value)}{count}"


def _calibration_comment(fit: SensorFit) -> str:
    if not (math.isfinite(fit.v_scale) or math.isfinite(fit.omega_scale)):
        return "# odometry calibration: not estimated"
    parts = []
    if math.isfinite(fit.v_scale):
        parts.append(f"v × {fit.v_scale:.3g}")
    if math.isfinite(fit.omega_scale):
        k = f"{fit.omega_scale:.3g}".replace("-", "−")
        part = f"ω × {k}"
        if fit.swapped:
            part += " (left/right swapped?)"
        parts.append(part)
    if math.isfinite(fit.wheel_base_effective):
        parts.append(
            f"effective wheel base {fit.wheel_base_effective:.3g} m "
            f"(printed {fit.wheel_base:.4g} m)"
        )
    hold = f"; odometry held {fit.odometry_hold}" if fit.odometry_hold else ""
    return f"# odometry calibration (true ≈ scale × measured): {', '.join(parts)}{hold}"
