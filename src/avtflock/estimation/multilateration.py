"""Linear least-squares multilateration of a 2-D position from ranges to known anchors.

A GPS-denied robot measures its distance ``d_m`` to ``M`` neighbours ("anchors") whose positions
``(x_m, y_m)`` are known (they have GPS). Subtracting the first range equation
``(x - x_1)^2 + (y - y_1)^2 = d_1^2`` from the others removes the quadratic terms and leaves the
linear system ``X b = Y`` of paper eq. (18)-(20), solved here in the least-squares sense.

The solver is one compiled kernel, :func:`multilaterate_row` (one robot, a usable-anchor mask,
no allocation: the step loop calls it), with :func:`refine_row` (Gauss–Newton, plain or Huber
loss, on the range residuals themselves, :func:`residual_cost`). The Python entry points wrap
them with input checks:

* :func:`multilaterate` -- one robot, raises :class:`DegenerateGeometryError` when the anchors
  cannot fix a position;
* :func:`multilaterate_batch` -- many robots against shared anchors with a validity mask and an
  ``ok`` flag instead of exceptions;
* :func:`refine_positions`, :func:`range_residual_cost` -- the refinement over rows.

The tests check them against :func:`numpy.linalg.lstsq` and :func:`scipy.optimize.least_squares`.

References
----------
Paper §4.3, eq. (18)-(20), with the sign correction of NOTES.md item 3 (the seed text prints the
signs of the ``d^2`` terms the wrong way round). A. Savvides, C.-C. Han, M. B. Srivastava,
"Dynamic fine-grained localization in ad-hoc networks of sensors", MobiCom 2001.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from avtflock._jit import kernel

__all__ = [
    "DegenerateGeometryError",
    "multilaterate",
    "multilaterate_batch",
    "multilateration_condition",
    "multilaterate_row",
    "range_residual_cost",
    "refine_positions",
    "refine_row",
    "refine_with_bias_row",
    "residual_cost",
]


class DegenerateGeometryError(ValueError):
    """The anchors cannot determine a unique 2-D position.

    Raised when there are fewer than 3 anchors, or when the anchors are (near-)collinear, i.e.
    the condition number of the matrix ``X`` of eq. (19) exceeds the caller's ``max_condition``.
    """


def _check_max_condition(max_condition: float) -> float:
    value = float(max_condition)
    if not (math.isfinite(value) and value >= 1.0):
        raise ValueError(
            f"max_condition must be a finite number >= 1 (a condition number is never < 1), "
            f"got {max_condition!r}"
        )
    return value


def _check_anchors(anchors: np.ndarray) -> np.ndarray:
    anchors = np.asarray(anchors, dtype=float)
    if anchors.ndim != 2 or anchors.shape[1] != 2:
        raise ValueError(f"anchors must have shape (M, 2), got {anchors.shape}")
    if not np.all(np.isfinite(anchors)):
        raise ValueError("anchors must be finite (no NaN or inf)")
    return anchors


#: Step halvings tried before a Gauss–Newton step is given up (the cost must decrease).
MAX_STEP_HALVINGS = 8
#: Gauss–Newton steps shorter than this (m) are taken without the cost test: near the minimum
#: the cost change is below rounding, and the test would decide on rounding noise.
SMALL_STEP = 1e-6
#: Refinement codes of :class:`MultilaterationRecord`.
REFINE_CODES = {"none": 0, "gauss-newton": 1, "huber": 2}


class MultilaterationRecord(NamedTuple):
    """Multilateration and refinement parameters for the compiled kernels."""

    max_condition: float
    refine: int  # REFINE_CODES
    refine_iterations: int
    huber_scale: float
    range_bias: bool = False  # also estimate a common range bias (refine_with_bias_row)


@kernel(inline="always")
def _ml_row(anchors, ranges, ref: int, j: int) -> tuple[float, float, float]:
    """Row j of eq. (19)-(20) in coordinates shifted to anchor ``ref`` (NOTES.md sign fix)."""
    sx = anchors[j, 0] - anchors[ref, 0]
    sy = anchors[j, 1] - anchors[ref, 1]
    y = -ranges[ref] * ranges[ref] - (sx * sx + sy * sy) + ranges[j] * ranges[j]
    return -2.0 * sx, -2.0 * sy, y


@kernel(inline="always")
def triangular_singular_values(f: float, g: float, h: float) -> tuple[float, float]:
    """Singular values (s_max, s_min) of the upper-triangular [[f, g], [0, h]], accurate to a
    few ulps even when they are nearly equal (the textbook closed form from the eigenvalues
    of RᵀR loses half the digits there: sqrt of a cancelling discriminant). The two-by-two
    case of the Demmel–Kahan analysis (LAPACK's ``dlas2``): with m = max(|f|, |h|),
    n = min(|f|, |h|), s_min = n·c and s_max = m / c, c = 2 / (√((1 + n/m)² + (g/m)²) +
    √((1 − n/m)² + (g/m)²)), rescaled by |g| when |g| ≥ m so that nothing overflows."""
    fa = abs(f)
    ga = abs(g)
    ha = abs(h)
    mn = min(fa, ha)
    mx = max(fa, ha)
    if mn == 0.0:
        if mx == 0.0:
            return ga, 0.0
        big = max(mx, ga)
        small = min(mx, ga)
        return big * math.sqrt(1.0 + (small / big) ** 2), 0.0
    if ga < mx:
        a_s = 1.0 + mn / mx
        a_t = (mx - mn) / mx
        a_u = (ga / mx) ** 2
        c = 2.0 / (math.sqrt(a_s * a_s + a_u) + math.sqrt(a_t * a_t + a_u))
        return mx / c, mn * c
    a_u = mx / ga
    if a_u == 0.0:  # |g| dominates beyond the range of doubles
        return ga, (mn * mx) / ga
    a_s = 1.0 + mn / mx
    a_t = (mx - mn) / mx
    c = 1.0 / (math.sqrt(1.0 + (a_s * a_u) ** 2) + math.sqrt(1.0 + (a_t * a_u) ** 2))
    return ga / (c + c), 2.0 * (mn * c) * a_u


@kernel(_nrt=False)
def multilaterate_row(
    anchors: np.ndarray, ranges: np.ndarray, usable: np.ndarray, max_cond: float
) -> tuple[bool, float, float, float]:
    """Least-squares multilateration of one robot, eq. (18)-(20) with NOTES.md's sign fix.

    Returns (ok, x, y, cond). Coordinates are shifted to the first usable anchor. X (M−1 × 2)
    is factored X = QR by Gram–Schmidt with one re-orthogonalisation ("twice is enough"),
    streaming over the rows without allocating; cond(X) = cond(R) from R's singular values
    (:func:`triangular_singular_values`); then R b = Qᵀy. No normal equations, no inverse.
    Not ok (NaN position) with fewer than 3 usable anchors or cond(X) > ``max_cond`` (cond =
    inf when X is singular).
    """
    m = anchors.shape[0]
    count = 0
    ref = -1
    for j in range(m):
        if usable[j]:
            if ref < 0:
                ref = j
            count += 1
    if count < 3:
        return False, np.nan, np.nan, np.inf
    # column 1: r11 = ‖x1‖, q1 = x1 / r11
    r11 = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, _, _ = _ml_row(anchors, ranges, ref, j)
            r11 += x1 * x1
    r11 = math.sqrt(r11)
    if not r11 > 0.0:
        return False, np.nan, np.nan, np.inf
    # column 2 against q1, twice: v = x2 − (r12 + c) q1
    r12 = 0.0
    qy1 = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, x2, y = _ml_row(anchors, ranges, ref, j)
            r12 += x1 * x2
            qy1 += x1 * y
    r12 /= r11
    qy1 /= r11
    corr = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, x2, _ = _ml_row(anchors, ranges, ref, j)
            corr += (x1 / r11) * (x2 - r12 * x1 / r11)
    r12 += corr
    r22 = 0.0
    qy2 = 0.0
    for j in range(m):
        if usable[j] and j != ref:
            x1, x2, y = _ml_row(anchors, ranges, ref, j)
            v = x2 - r12 * x1 / r11
            r22 += v * v
            qy2 += v * y
    r22 = math.sqrt(r22)
    s1, s2 = triangular_singular_values(r11, r12, r22)
    cond = s1 / s2 if s2 > 0.0 else np.inf
    if not s2 > 0.0 or s1 / s2 > max_cond:
        return False, np.nan, np.nan, cond
    qy2 /= r22
    by = qy2 / r22
    bx = (qy1 - r12 * by) / r11
    return True, bx + anchors[ref, 0], by + anchors[ref, 1], cond


@kernel(_nrt=False)
def residual_cost(
    anchors: np.ndarray,
    ranges: np.ndarray,
    m: int,
    x: float,
    y: float,
    huber: bool,
    s: float,
    bias: float = 0.0,
) -> float:
    """Σ_j ρ(‖x − a_j‖ + b − r_j) over the first m anchors (b: a range bias common to all,
    0 by default): ρ(e) = e²/2, or Huber's e²/2 for |e| ≤ s and s·(|e| − s/2) beyond."""
    total = 0.0
    for a in range(m):
        dx = x - anchors[a, 0]
        dy = y - anchors[a, 1]
        e = math.sqrt(dx * dx + dy * dy) + bias - ranges[a]
        if huber and abs(e) > s:
            total += s * (abs(e) - 0.5 * s)
        else:
            total += 0.5 * e * e
    return total


@kernel(_nrt=False)
def refine_row(
    anchors: np.ndarray,
    ranges: np.ndarray,
    m: int,
    x: float,
    y: float,
    iterations: int,
    huber: bool,
    s: float,
) -> tuple[float, float]:
    """Gauss–Newton refinement of one multilaterated position on the range residuals of the
    first m anchors (Huber: iteratively reweighted, w_j = min(1, s/|e_j|)).

    Each of the ``iterations`` steps solves the 2 × 2 normal equations (Jᵀ W J) δ = −Jᵀ W e in
    closed form and takes the longest of δ, δ/2, … (at most MAX_STEP_HALVINGS halvings) that
    lowers :func:`residual_cost`; a singular normal matrix or no lower cost keeps the
    position; steps shorter than SMALL_STEP are taken as they are (converged).
    """
    for _ in range(iterations):
        a11 = 0.0
        a12 = 0.0
        a22 = 0.0
        g1 = 0.0
        g2 = 0.0
        for a in range(m):
            dx = x - anchors[a, 0]
            dy = y - anchors[a, 1]
            h = math.sqrt(dx * dx + dy * dy)
            if not h > 0.0:
                continue
            jx = dx / h
            jy = dy / h
            e = h - ranges[a]
            wgt = min(1.0, s / max(abs(e), 1e-300)) if huber else 1.0
            a11 += wgt * jx * jx
            a12 += wgt * jx * jy
            a22 += wgt * jy * jy
            g1 += wgt * jx * e
            g2 += wgt * jy * e
        det = a11 * a22 - a12 * a12
        if not det > 1e-12 * (a11 + a22) ** 2:
            continue
        sx = -(a22 * g1 - a12 * g2) / det
        sy = -(a11 * g2 - a12 * g1) / det
        if not (math.isfinite(sx) and math.isfinite(sy)):
            continue
        if math.sqrt(sx * sx + sy * sy) < SMALL_STEP:  # converged: no cost test on rounding
            x += sx
            y += sy
            continue
        cost = residual_cost(anchors, ranges, m, x, y, huber, s)
        scale = 1.0
        for _ in range(MAX_STEP_HALVINGS + 1):
            tx = x + scale * sx
            ty = y + scale * sy
            if residual_cost(anchors, ranges, m, tx, ty, huber, s) < cost:
                x = tx
                y = ty
                break
            scale *= 0.5
    return x, y


@kernel(_nrt=False)
def refine_with_bias_row(
    anchors: np.ndarray,
    ranges: np.ndarray,
    m: int,
    x: float,
    y: float,
    iterations: int,
    huber: bool,
    s: float,
) -> tuple[float, float, float]:
    """Gauss–Newton on (x, y, b) for ranges with a common bias b: r_j = ‖x − a_j‖ + b + noise
    (a UWB radio's antenna delay, the same on every link, like a GNSS receiver's clock bias).
    Needs m ≥ 4 anchors (three unknowns and one to spare), else returns (x, y, 0) unchanged.

    Starts at b = 0 from (x, y) refined first by :func:`refine_row` (from the linear solution
    of eq. (18)-(20), whose error under a bias is large enough to lead the joint iteration
    astray: on the libRSF log, 1.3 m worst case instead of 0.5 m); each step solves the
    3 × 3 normal equations (Jᵀ W J) δ = −Jᵀ W e, J_j = [(x − a_j)ᵀ / ‖x − a_j‖, 1], by
    Cramer's rule, with the step halving of :func:`refine_row` on :func:`residual_cost`
    (Huber weights as there). A singular normal matrix (anchors that cannot separate b from
    the position) keeps the current point.
    """
    b = 0.0
    if m < 4:
        return x, y, b
    x, y = refine_row(anchors, ranges, m, x, y, iterations, huber, s)
    for _ in range(iterations):
        a11 = a12 = a13 = a22 = a23 = a33 = 0.0
        g1 = g2 = g3 = 0.0
        for a in range(m):
            dx = x - anchors[a, 0]
            dy = y - anchors[a, 1]
            h = math.sqrt(dx * dx + dy * dy)
            if not h > 0.0:
                continue
            jx = dx / h
            jy = dy / h
            e = h + b - ranges[a]
            wgt = min(1.0, s / max(abs(e), 1e-300)) if huber else 1.0
            a11 += wgt * jx * jx
            a12 += wgt * jx * jy
            a13 += wgt * jx
            a22 += wgt * jy * jy
            a23 += wgt * jy
            a33 += wgt
            g1 += wgt * jx * e
            g2 += wgt * jy * e
            g3 += wgt * e
        c11 = a22 * a33 - a23 * a23  # cofactors of the symmetric normal matrix
        c12 = a13 * a23 - a12 * a33
        c13 = a12 * a23 - a13 * a22
        det = a11 * c11 + a12 * c12 + a13 * c13
        if not det > 1e-12 * (a11 + a22 + a33) ** 3:
            break
        c22 = a11 * a33 - a13 * a13
        c23 = a12 * a13 - a11 * a23
        c33 = a11 * a22 - a12 * a12
        sx = -(c11 * g1 + c12 * g2 + c13 * g3) / det
        sy = -(c12 * g1 + c22 * g2 + c23 * g3) / det
        sb = -(c13 * g1 + c23 * g2 + c33 * g3) / det
        if not (math.isfinite(sx) and math.isfinite(sy) and math.isfinite(sb)):
            break
        if math.sqrt(sx * sx + sy * sy + sb * sb) < SMALL_STEP:
            x += sx
            y += sy
            b += sb
            continue
        cost = residual_cost(anchors, ranges, m, x, y, huber, s, b)
        scale = 1.0
        for _ in range(MAX_STEP_HALVINGS + 1):
            tx = x + scale * sx
            ty = y + scale * sy
            tb = b + scale * sb
            if residual_cost(anchors, ranges, m, tx, ty, huber, s, tb) < cost:
                x = tx
                y = ty
                b = tb
                break
            scale *= 0.5
    return x, y, b


# ----------------------------------------------------------------- Python entry points


@kernel
def _batch(anchors, ranges, valid, max_cond):
    n = ranges.shape[0]
    out = np.full((n, 2), np.nan)
    ok = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        good, x, y, _ = multilaterate_row(anchors, ranges[i], valid[i], max_cond)
        if good:
            ok[i] = True
            out[i, 0] = x
            out[i, 1] = y
    return out, ok


@kernel
def _valid_row(anchors, ranges, valid, i, a, r) -> int:
    """Robot i's valid anchors and ranges packed into a, r; returns their count."""
    k = 0
    for j in range(ranges.shape[1]):
        if valid[i, j]:
            a[k, 0] = anchors[i, j, 0]
            a[k, 1] = anchors[i, j, 1]
            r[k] = ranges[i, j]
            k += 1
    return k


@kernel
def _refine_all(positions, anchors, ranges, valid, iterations, huber, s):
    out = positions.copy()
    a = np.empty((ranges.shape[1], 2))
    r = np.empty(ranges.shape[1])
    for i in range(positions.shape[0]):
        if math.isfinite(out[i, 0]) and math.isfinite(out[i, 1]):
            k = _valid_row(anchors, ranges, valid, i, a, r)
            out[i, 0], out[i, 1] = refine_row(a, r, k, out[i, 0], out[i, 1], iterations, huber, s)
    return out


@kernel
def _costs(positions, anchors, ranges, valid, huber, s):
    out = np.zeros(positions.shape[0])
    a = np.empty((ranges.shape[1], 2))
    r = np.empty(ranges.shape[1])
    for i in range(positions.shape[0]):
        k = _valid_row(anchors, ranges, valid, i, a, r)
        out[i] = residual_cost(a, r, k, positions[i, 0], positions[i, 1], huber, s)
    return out


def multilateration_condition(anchors: np.ndarray) -> float:
    """Condition number of the multilateration matrix ``X`` of eq. (19) (first anchor: the
    reference): s_max/s_min of X, dimensionless and scale-invariant; ``inf`` when M < 3 or the
    anchors are exactly collinear / coincident (or closer than ~1e-150 m, where X's squared
    entries underflow). Range errors are amplified by up to that
    factor in the position estimate. ValueError if ``anchors`` is not a finite (M, 2) array."""
    anchors = np.ascontiguousarray(_check_anchors(anchors))
    m = anchors.shape[0]
    if m < 3:
        return math.inf
    _, _, _, cond = multilaterate_row(anchors, np.zeros(m), np.ones(m, dtype=bool), math.inf)
    return float(cond)


def multilaterate(
    anchors: np.ndarray, ranges: np.ndarray, *, max_condition: float = 1e6
) -> np.ndarray:
    """Estimate one robot's position (2,) in m from its ranges (M,) to ``M >= 3`` anchors
    (M, 2): eq. (18)-(20), sign-corrected, solved in the least-squares sense by
    :func:`multilaterate_row` (coordinates shifted to the first anchor; (XᵀX)⁻¹ never formed).

    Raises
    ------
    DegenerateGeometryError
        Fewer than 3 anchors, or cond(X) > ``max_condition`` ((near-)collinear anchors).
    ValueError
        Shapes that do not match, non-finite anchors, negative or non-finite ranges.

    References
    ----------
    Paper §4.3, eq. (18)-(20); NOTES.md item 3 (sign correction); Savvides et al. (2001).
    """
    max_condition = _check_max_condition(max_condition)
    anchors = np.ascontiguousarray(_check_anchors(anchors))
    ranges = np.ascontiguousarray(np.asarray(ranges, dtype=float))
    if ranges.shape != (anchors.shape[0],):
        raise ValueError(f"ranges must have shape ({anchors.shape[0]},), got {ranges.shape}")
    if not np.all(np.isfinite(ranges)) or np.any(ranges < 0.0):
        raise ValueError("ranges must be finite and >= 0")
    if anchors.shape[0] < 3:
        raise DegenerateGeometryError(
            f"need at least 3 anchors to fix a 2-D position, got {anchors.shape[0]}"
        )
    usable = np.ones(anchors.shape[0], dtype=bool)
    ok, x, y, cond = multilaterate_row(anchors, ranges, usable, max_condition)
    if not ok:
        raise DegenerateGeometryError(
            f"anchors are (near-)collinear: condition number {cond:.1e} > max_condition "
            f"{max_condition:.0e}"
        )
    return np.array([x, y])


def multilaterate_batch(
    anchors: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    *,
    max_condition: float = 1e6,
    check: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Multilaterate N robots against M shared anchors (M, 2) with their ranges (N, M) and a
    validity mask (N, M); row n is solved as ``multilaterate(anchors[valid[n]],
    ranges[n, valid[n]])`` would (its first valid anchor is the reference).

    Returns (positions (N, 2), NaN where not ok; ok (N,) bool: False with fewer than 3 valid
    anchors or cond(X) > max_condition). Invalid entries of ``ranges`` may be NaN; valid ones
    must be finite and >= 0 (ValueError, unless ``check`` is False).
    """
    if check:
        max_condition = _check_max_condition(max_condition)
        anchors = _check_anchors(anchors)
    m = anchors.shape[0]
    ranges = np.asarray(ranges, dtype=float)
    valid = np.asarray(valid)
    if check:
        if ranges.ndim != 2 or ranges.shape[1] != m:
            raise ValueError(f"ranges must have shape (N, M) with M = {m}, got {ranges.shape}")
        if valid.shape != ranges.shape:
            raise ValueError(
                f"valid must have the same shape as ranges {ranges.shape}, got {valid.shape}"
            )
        if valid.dtype != np.bool_:
            raise ValueError(f"valid must be a boolean array, got dtype {valid.dtype}")
        used = np.where(valid, ranges, 0.0)
        if not np.all(np.isfinite(used)):
            raise ValueError("ranges must be finite wherever valid is True")
        if np.any(used < 0.0):
            raise ValueError("ranges must be >= 0 wherever valid is True")
    a = np.ascontiguousarray(anchors, dtype=float)
    return _batch(a, np.ascontiguousarray(ranges), np.ascontiguousarray(valid), max_condition)


def _per_robot_anchors(anchors: np.ndarray, n: int, m: int) -> np.ndarray:
    anchors = np.asarray(anchors, dtype=float)
    if anchors.shape == (m, 2):
        anchors = np.broadcast_to(anchors, (n, m, 2))
    if anchors.shape != (n, m, 2):
        raise ValueError(f"anchors must have shape ({m}, 2) or ({n}, {m}, 2), got {anchors.shape}")
    return np.ascontiguousarray(anchors)


def range_residual_cost(
    positions: np.ndarray,
    anchors: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    huber_scale: float | None = None,
) -> np.ndarray:
    """:func:`residual_cost` per row (N,): positions (N, 2), anchors (M, 2) or (N, M, 2),
    ranges and valid (N, M); ``huber_scale`` = s for Huber's loss, None for e²/2."""
    x = np.ascontiguousarray(np.asarray(positions, dtype=float))
    r = np.ascontiguousarray(np.asarray(ranges, dtype=float))
    a = _per_robot_anchors(anchors, *r.shape)
    huber = huber_scale is not None
    return _costs(x, a, r, np.ascontiguousarray(valid), huber, float(huber_scale or 0.0))


def refine_positions(
    positions: np.ndarray,
    anchors: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    *,
    iterations: int = 5,
    huber_scale: float | None = None,
) -> np.ndarray:
    """:func:`refine_row` for every row: positions (N, 2) (rows with NaN returned as they
    are), anchors (M, 2) or (N, M, 2), ranges and valid (N, M), ``iterations`` ≥ 1,
    ``huber_scale`` > 0 or None (plain least squares). Returns new positions (N, 2).
    ``scipy.optimize.least_squares`` finds the same minimiser (tested)."""
    if int(iterations) < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    if huber_scale is not None and not huber_scale > 0:
        raise ValueError(f"huber_scale must be > 0, got {huber_scale}")
    x = np.ascontiguousarray(np.asarray(positions, dtype=float))
    r = np.ascontiguousarray(np.asarray(ranges, dtype=float))
    a = _per_robot_anchors(anchors, *r.shape)
    huber = huber_scale is not None
    s = float(huber_scale or 0.0)
    return _refine_all(x, a, r, np.ascontiguousarray(valid), int(iterations), huber, s)
