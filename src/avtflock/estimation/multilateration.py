"""Linear least-squares multilateration of a 2-D position from ranges to known anchors.

A GPS-denied robot measures its distance ``d_m`` to ``M`` neighbours ("anchors") whose positions
``(x_m, y_m)`` are known (they have GPS). Subtracting the first range equation
``(x - x_1)^2 + (y - y_1)^2 = d_1^2`` from the others removes the quadratic terms and leaves the
linear system ``X b = Y`` of paper eq. (18)-(20), solved here in the least-squares sense.

Two entry points share the same mathematics but not the same code, so that each checks the
other in the tests:

* :func:`multilaterate` -- one robot, raises :class:`DegenerateGeometryError` when the anchors
  cannot fix a position;
* :func:`multilaterate_batch` -- all robots at once (the engine's hot path), with a validity
  mask and an ``ok`` flag instead of exceptions.

:func:`refine_positions` then optionally refines the linear solution by Gauss–Newton (plain or
Huber loss, :func:`range_residual_cost`) on the range residuals themselves.

References
----------
Paper §4.3, eq. (18)-(20), with the sign correction of NOTES.md item 3 (the seed text prints the
signs of the ``d^2`` terms the wrong way round). A. Savvides, C.-C. Han, M. B. Srivastava,
"Dynamic fine-grained localization in ad-hoc networks of sensors", MobiCom 2001.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "DegenerateGeometryError",
    "multilaterate",
    "multilaterate_batch",
    "multilateration_condition",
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


def _condition_from_singular_values(s: np.ndarray) -> np.ndarray:
    """cond = s_max / s_min along the last axis; inf where s_min == 0 (rank-deficient X)."""
    s_max = s[..., 0]
    s_min = s[..., -1]
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        cond = np.where(s_min > 0.0, s_max / np.where(s_min > 0.0, s_min, 1.0), np.inf)
    return cond


def _design_matrix(anchors_shifted: np.ndarray) -> np.ndarray:
    # Eq. (19) with the reference anchor moved to the origin: rows 2(0 - x_i, 0 - y_i).
    return -2.0 * anchors_shifted[1:]


def multilateration_condition(anchors: np.ndarray) -> float:
    """Condition number of the multilateration matrix ``X`` of eq. (19).

    Parameters
    ----------
    anchors : numpy.ndarray, shape (M, 2)
        Anchor positions in m. The first anchor is the reference of eq. (19).

    Returns
    -------
    float
        ``s_max / s_min`` of ``X`` (shape ``(M - 1, 2)``), dimensionless and scale-invariant;
        ``inf`` when ``M < 3`` or the anchors are exactly collinear / coincident. Large values
        mean range errors are amplified by up to that factor in the position estimate.

    Raises
    ------
    ValueError
        If ``anchors`` is not a finite ``(M, 2)`` array.

    References
    ----------
    Paper eq. (19).
    """
    anchors = _check_anchors(anchors)
    if anchors.shape[0] < 3:
        return math.inf
    x = _design_matrix(anchors - anchors[0])
    s = np.linalg.svd(x, compute_uv=False)
    return float(_condition_from_singular_values(s))


def multilaterate(
    anchors: np.ndarray, ranges: np.ndarray, *, max_condition: float = 1e6
) -> np.ndarray:
    """Estimate one robot's position from its ranges to ``M >= 3`` anchors.

    Solves ``X b = Y`` (eq. 18-20, sign-corrected) in the least-squares sense with an SVD-based
    solver (:func:`numpy.linalg.lstsq`); ``(X^T X)^{-1}`` is never formed, since doing so
    squares the condition number. The rows of eq. (19)-(20) are

    ``X_i = 2 (x_1 - x_i, y_1 - y_i)``,
    ``Y_i = delta - x_i^2 - y_i^2 + d_i^2``,  ``delta = x_1^2 + y_1^2 - d_1^2``,  ``i = 2..M``.

    For numerical conditioning the coordinates are first shifted so the reference (first)
    anchor is at the origin, and the solution is shifted back. This is the same solution
    mathematically (``X`` depends only on anchor differences and ``Y`` changes by exactly
    ``X`` times the shift), but it avoids cancellation between large ``x_i^2`` terms when the
    scene is far from the origin.

    Parameters
    ----------
    anchors : numpy.ndarray, shape (M, 2)
        Known anchor positions in m; ``anchors[0]`` is the reference anchor of eq. (19).
    ranges : numpy.ndarray, shape (M,)
        Measured distances in m from the robot to each anchor, ``>= 0``.
    max_condition : float, keyword-only, default 1e6
        Largest accepted condition number of ``X`` (dimensionless, ``>= 1``). Above it the
        geometry is treated as degenerate rather than returning an unreliable point.

    Returns
    -------
    numpy.ndarray, shape (2,)
        Estimated position ``(x, y)`` in m.

    Raises
    ------
    DegenerateGeometryError
        If ``M < 3`` or ``cond(X) > max_condition`` (``cond = inf`` for exactly collinear or
        coincident anchors). The message says which.
    ValueError
        On shape mismatch, non-finite inputs, negative ranges or invalid ``max_condition``.

    See Also
    --------
    multilaterate_batch : the vectorised version for many robots with validity masks.

    References
    ----------
    Paper §4.3, eq. (18)-(20); NOTES.md §3 sign correction (``+d_i^2`` in ``Y_i``, ``-d_1^2`` in
    ``delta``); Savvides et al. (2001).
    """
    max_condition = _check_max_condition(max_condition)
    anchors = _check_anchors(anchors)
    ranges = np.asarray(ranges, dtype=float)
    if ranges.shape != (anchors.shape[0],):
        raise ValueError(
            f"ranges must have shape (M,) = ({anchors.shape[0]},) to match anchors, "
            f"got {ranges.shape}"
        )
    if not np.all(np.isfinite(ranges)):
        raise ValueError("ranges must be finite (no NaN or inf)")
    if np.any(ranges < 0.0):
        raise ValueError("ranges must be >= 0")
    m = anchors.shape[0]
    if m < 3:
        raise DegenerateGeometryError(f"need at least 3 anchors, got {m}")

    origin = anchors[0]
    shifted = anchors - origin
    x = _design_matrix(shifted)
    d2 = ranges * ranges
    # Eq. (20) with x_1 = y_1 = 0 after the shift: delta = -d_1^2.
    y = -d2[0] - np.sum(shifted[1:] ** 2, axis=1) + d2[1:]
    # rcond=0: never truncate; degenerate cases are rejected below via the condition number.
    b, _, _, s = np.linalg.lstsq(x, y, rcond=0.0)
    cond = float(_condition_from_singular_values(s))
    if not cond <= max_condition:
        raise DegenerateGeometryError(
            f"anchors are (near-)collinear: condition number {cond:.1e} > max_condition "
            f"{max_condition:.0e}"
        )
    return b + origin


def multilaterate_batch(
    anchors: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    *,
    max_condition: float = 1e6,
    check: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Multilaterate ``N`` robots at once against ``M`` shared anchors with a validity mask.

    Row ``n`` is solved exactly as ``multilaterate(anchors[valid[n]], ranges[n, valid[n]])``
    would solve it: its first valid anchor is the reference of eq. (19), coordinates are
    shifted so that anchor is at the origin, and eq. (18)-(20) are solved by least squares.
    Instead of dropping invalid anchors, their rows of ``X`` and ``Y`` (and the reference's own
    row) are set to zero, which leaves the least-squares solution and the nonzero singular
    values unchanged; this keeps every row the same shape ``(M, 2)`` so that one batched SVD
    solves all robots without a Python loop.

    Parameters
    ----------
    anchors : numpy.ndarray, shape (M, 2)
        Anchor positions in m, shared by all robots. Must be finite.
    ranges : numpy.ndarray, shape (N, M)
        ``ranges[n, m]`` is robot ``n``'s measured distance in m to anchor ``m``. Entries where
        ``valid`` is False are ignored and may be NaN; valid entries must be finite and ``>= 0``.
    valid : numpy.ndarray of bool, shape (N, M)
        Which ranges robot ``n`` may use.
    max_condition : float, keyword-only, default 1e6
        Largest accepted condition number of each row's ``X`` (dimensionless, ``>= 1``).
    check : bool, keyword-only, default True
        Validate the inputs. The engine passes False for inputs it built itself (finite
        anchors, valid ranges >= 0), since validation costs as much as the solve for small N.

    Returns
    -------
    positions : numpy.ndarray, shape (N, 2)
        Estimated positions in m; rows where ``ok`` is False are NaN.
    ok : numpy.ndarray of bool, shape (N,)
        False for rows with fewer than 3 valid anchors or with ``cond(X) > max_condition``.

    Raises
    ------
    ValueError
        On shape mismatch, non-bool ``valid``, non-finite anchors, non-finite or negative valid
        ranges, or invalid ``max_condition``.

    See Also
    --------
    multilaterate : the scalar version, which raises on degenerate geometry.

    References
    ----------
    Paper §4.3, eq. (18)-(20); NOTES.md §3 sign correction; Savvides et al. (2001).
    """
    if check:
        max_condition = _check_max_condition(max_condition)
        anchors = _check_anchors(anchors)
    m = anchors.shape[0]
    if check:
        ranges = np.asarray(ranges, dtype=float)
        valid = np.asarray(valid)
        if ranges.ndim != 2 or ranges.shape[1] != m:
            raise ValueError(f"ranges must have shape (N, M) with M = {m}, got {ranges.shape}")
        if valid.shape != ranges.shape:
            raise ValueError(
                f"valid must have the same shape as ranges {ranges.shape}, got {valid.shape}"
            )
        if valid.dtype != np.bool_:
            raise ValueError(f"valid must be a boolean array, got dtype {valid.dtype}")
    # Only valid entries are inspected, so NaN placeholders elsewhere are allowed.
    used = np.where(valid, ranges, 0.0)
    if check:
        if not np.all(np.isfinite(used)):
            raise ValueError("ranges must be finite wherever valid is True")
        if np.any(used < 0.0):
            raise ValueError("ranges must be >= 0 wherever valid is True")

    n = ranges.shape[0]
    positions = np.full((n, 2), np.nan)
    ok = np.zeros(n, dtype=bool)
    if n == 0 or m < 3:
        return positions, ok

    rows = np.arange(n)
    ref = np.argmax(valid, axis=1)  # first valid anchor (0 if none; such rows fail below)
    origin = anchors[ref]  # (N, 2)
    shifted = anchors[None, :, :] - origin[:, None, :]  # (N, M, 2)
    d2 = used * used  # (N, M)
    use_row = valid.copy()
    use_row[rows, ref] = False  # the reference equation was subtracted from the others

    # Eq. (19)-(20) in shifted coordinates, zero rows for unused equations.
    x = np.where(use_row[:, :, None], -2.0 * shifted, 0.0)  # (N, M, 2)
    y = np.where(
        use_row,
        -d2[rows, ref][:, None] - np.sum(shifted**2, axis=2) + d2,
        0.0,
    )  # (N, M)

    u, s, vt = np.linalg.svd(x, full_matrices=False)  # (N, M, 2), (N, 2), (N, 2, 2)
    cond = _condition_from_singular_values(s)
    ok = (np.count_nonzero(valid, axis=1) >= 3) & (cond <= max_condition)

    # b = V diag(1/s) U^T Y; rows that fail get a dummy 1/s and are overwritten with NaN.
    s_safe = np.where(ok[:, None], s, 1.0)
    coeffs = np.einsum("nmk,nm->nk", u, y) / s_safe
    b = np.einsum("nkj,nk->nj", vt, coeffs)
    positions = np.where(ok[:, None], b + origin, np.nan)
    return positions, ok


#: Step halvings tried before a Gauss–Newton step is given up (the cost must decrease).
MAX_STEP_HALVINGS = 8
#: Gauss–Newton steps shorter than this (m) are taken without the cost test: near the minimum
#: the cost change is below rounding, and the test would decide on rounding noise.
SMALL_STEP = 1e-6


def range_residual_cost(
    positions: np.ndarray,
    anchors: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    huber_scale: float | None = None,
) -> np.ndarray:
    """Σ_j ρ(‖x − a_j‖ − r_j) per row: ρ(e) = e²/2, or Huber's e²/2 for |e| ≤ s and
    s·(|e| − s/2) beyond (``huber_scale`` = s). Shapes as in :func:`refine_positions`."""
    x = np.asarray(positions, dtype=float)
    d = x[:, None, :] - anchors
    e = np.where(valid, np.hypot(d[..., 0], d[..., 1]) - np.where(valid, ranges, 0.0), 0.0)
    if huber_scale is None:
        rho = 0.5 * e * e
    else:
        a = np.abs(e)
        rho = np.where(a <= huber_scale, 0.5 * e * e, huber_scale * (a - 0.5 * huber_scale))
    return np.sum(rho, axis=1)


def refine_positions(
    positions: np.ndarray,
    anchors: np.ndarray,
    ranges: np.ndarray,
    valid: np.ndarray,
    *,
    iterations: int = 5,
    huber_scale: float | None = None,
) -> np.ndarray:
    """Gauss–Newton refinement of multilaterated positions on the range residuals.

    Minimises Σ_j ρ(‖x − a_j‖ − r_j) over x for every row, starting from ``positions`` (the
    linear solution of eq. (18)-(20)): ρ(e) = e²/2 (plain nonlinear least squares) or, with
    ``huber_scale`` = s, Huber's loss (quadratic for |e| ≤ s, linear beyond), by iteratively
    reweighted Gauss–Newton with weights w_j = min(1, s / |e_j|). Each of the ``iterations``
    steps solves the 2 × 2 normal equations (Jᵀ W J) δ = −Jᵀ W e in closed form and takes
    the longest of δ, δ/2, δ/4, … (at most ``MAX_STEP_HALVINGS`` halvings) that lowers the cost
    (:func:`range_residual_cost`); a row whose normal matrix is singular, or that finds no
    lower cost, keeps its position. Steps shorter than ``SMALL_STEP`` (converged: a cost
    change below rounding) are taken as they are.
    ``scipy.optimize.least_squares`` finds the same minimiser (tested); this form is
    vectorised over robots and has a twin in :mod:`avtflock.sim._loop`.

    Parameters
    ----------
    positions : (N, 2) — starting points; rows with NaN are returned as they are.
    anchors : (M, 2) shared anchors, or (N, M, 2) per robot.
    ranges, valid : (N, M) — measured ranges and which of them to use.
    iterations : int ≥ 1.
    huber_scale : float > 0 or None (plain least squares).
    """
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    if huber_scale is not None and not huber_scale > 0:
        raise ValueError(f"huber_scale must be > 0, got {huber_scale}")
    x = np.array(positions, dtype=float)
    a = np.asarray(anchors, dtype=float)
    if a.ndim == 2:
        a = np.broadcast_to(a, (x.shape[0],) + a.shape)
    r = np.where(valid, ranges, 0.0)
    for _ in range(iterations):
        d = x[:, None, :] - a  # (N, M, 2)
        h = np.hypot(d[..., 0], d[..., 1])
        use = valid & (h > 0)
        safe = np.where(use, h, 1.0)
        jx, jy = d[..., 0] / safe, d[..., 1] / safe
        e = np.where(use, h - r, 0.0)
        w = use.astype(float)
        if huber_scale is not None:
            w *= np.minimum(1.0, huber_scale / np.maximum(np.abs(e), 1e-300))
        a11 = np.sum(w * jx * jx, axis=1)
        a12 = np.sum(w * jx * jy, axis=1)
        a22 = np.sum(w * jy * jy, axis=1)
        g1 = np.sum(w * jx * e, axis=1)
        g2 = np.sum(w * jy * e, axis=1)
        det = a11 * a22 - a12 * a12
        pending = det > 1e-12 * (a11 + a22) ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.column_stack([-(a22 * g1 - a12 * g2) / det, -(a11 * g2 - a12 * g1) / det])
        pending &= np.isfinite(step).all(axis=1)
        small = pending & (np.hypot(step[:, 0], step[:, 1]) < SMALL_STEP)
        pending &= ~small
        cost = range_residual_cost(x, a, r, valid, huber_scale)
        new = x.copy()
        new[small] += step[small]
        scale = 1.0
        for _ in range(MAX_STEP_HALVINGS + 1):  # backtracking: first step that lowers the cost
            trial = x + scale * step
            better = pending & (range_residual_cost(trial, a, r, valid, huber_scale) < cost)
            new[better] = trial[better]
            pending &= ~better
            scale *= 0.5
        x = new
    return x
