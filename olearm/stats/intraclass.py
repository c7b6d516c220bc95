"""Intraclass correlation coefficients: the six forms of Shrout & Fleiss (1979).

Split out of :mod:`olearm.stats` (which re-exports everything here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special as _sps

from olearm.errors import OlearmError, ShapeError, UnknownNameError

__all__ = ["ICC_FORMS", "IccResult", "finite_array", "icc"]

ICC_FORMS = ("1,1", "2,1", "3,1", "1,k", "2,k", "3,k")
"""The six intraclass correlation forms of Shrout & Fleiss (1979)."""

FloatArray = NDArray[np.float64]

_EXACT_TOL = 1e-12
_DEN_TOL = 1e-8


@dataclass(frozen=True)
class IccResult:
    """One intraclass correlation coefficient with its test and confidence interval.

    Attributes:
        form: Shrout & Fleiss form, one of :data:`ICC_FORMS`.
        value: the coefficient (dimensionless, at most 1; may be negative).
        ci: ``(low, high)`` confidence interval at level ``1 - alpha``.
        f: F statistic of the test "ICC = 0" (``inf`` for exact agreement).
        df1: numerator degrees of freedom of ``f`` (``n - 1``).
        df2: denominator degrees of freedom (``n (k - 1)`` for forms 1, else
            ``(n - 1)(k - 1)``).
        p: one-sided p-value of ``f``.
        n: number of targets (rows).
        k: number of raters (columns).
        alpha: significance level of ``ci``.
    """

    form: str
    value: float
    ci: tuple[float, float]
    f: float
    df1: int
    df2: int
    p: float
    n: int
    k: int
    alpha: float = 0.05


def finite_array(x: ArrayLike, name: str, ndims: tuple[int, ...]) -> FloatArray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise OlearmError(f"{name}: not a numeric array ({exc})") from exc
    if arr.ndim not in ndims:
        expected = " or ".join(f"{d}-D" for d in ndims)
        raise ShapeError(name, expected, arr.shape)
    bad = int(np.count_nonzero(~np.isfinite(arr)))
    if bad:
        raise OlearmError(
            f"{name}: {bad} non-finite value(s) (NaN or inf); remove or interpolate missing "
            "samples first"
        )
    return arr


def _mean_squares(x: FloatArray) -> tuple[np.float64, np.float64, np.float64, np.float64]:
    n, k = x.shape
    grand = x.mean()
    row = x.mean(axis=1)
    col = x.mean(axis=0)
    ss_rows = float(k * ((row - grand) ** 2).sum())
    ss_cols = float(n * ((col - grand) ** 2).sum())
    ss_err = float(((x - row[:, None] - col[None, :] + grand) ** 2).sum())
    tiny = (_EXACT_TOL * float(np.abs(x - grand).max(initial=0.0))) ** 2 * n * k
    ss_rows, ss_cols, ss_err = (v if v > tiny else 0.0 for v in (ss_rows, ss_cols, ss_err))
    return (
        np.float64(ss_rows / (n - 1)),
        np.float64(ss_cols / (k - 1)),
        np.float64(ss_err / ((n - 1) * (k - 1))),
        np.float64((ss_cols + ss_err) / (n * (k - 1))),
    )


def _f_to_icc(f: float, k: int) -> float:
    if np.isinf(f):
        return 1.0
    return (f - 1.0) / (f + k - 1.0)


def _f_to_icck(f: float) -> float:
    return 1.0 - 1.0 / f


def _spearman_brown(r: float, k: int) -> float:
    return r * k / (1.0 + r * (k - 1))


def _icc2_ci(
    msb: float, msj: float, mse: float, n: int, k: int, value: float, alpha: float
) -> tuple[float, float]:
    a = n * (1.0 + (k - 1) * value) - k * value
    num = (n - 1) * (k - 1) * (k * value * msj + a * mse) ** 2
    den = (n - 1) * (k * value * msj) ** 2 + (a * mse) ** 2
    v = num / den
    f_u = float(_sps.fdtri(n - 1, v, 1 - alpha / 2))
    f_l = float(_sps.fdtri(v, n - 1, 1 - alpha / 2))
    c = k * msj + (k * n - k - n) * mse
    low = n * (msb / f_u - mse) / (c + n * msb / f_u)
    high = n * (f_l * msb - mse) / (c + n * f_l * msb)
    return low, high


def _icc_values(
    form: str, msb: float, msj: float, mse: float, msw: float, n: int, k: int, alpha: float
) -> tuple[float, tuple[float, float], float, int]:
    kind, average = form[0], form.endswith("k")
    if kind == "1":
        f, df2 = msb / msw, n * (k - 1)
    else:
        f, df2 = msb / mse, (n - 1) * (k - 1)
    if kind == "2":
        single = (msb - mse) / (msb + (k - 1) * mse + k * (msj - mse) / n)
        low, high = _icc2_ci(msb, msj, mse, n, k, single, alpha)
        if average:
            den = msb + (msj - mse) / n
            value = (msb - mse) / den if den > _DEN_TOL * (msb + (msj + mse) / n) else np.nan
            return value, (_spearman_brown(low, k), _spearman_brown(high, k)), f, df2
        return single, (low, high), f, df2
    f_low = f / float(_sps.fdtri(n - 1, df2, 1 - alpha / 2))
    f_high = f * float(_sps.fdtri(df2, n - 1, 1 - alpha / 2))
    if average:
        return _f_to_icck(f), (_f_to_icck(f_low), _f_to_icck(f_high)), f, df2
    return _f_to_icc(f, k), (_f_to_icc(f_low, k), _f_to_icc(f_high, k)), f, df2


def icc(x: ArrayLike, form: str = "3,1", alpha: float = 0.05) -> IccResult:
    """Intraclass correlation coefficient (Shrout & Fleiss 1979; McGraw & Wong 1996).

    Forms: "1,1"/"1,k" one-way random (each target rated by different raters); "2,1"/"2,k"
    two-way, absolute agreement (McGraw & Wong ICC(A,1)/ICC(A,k)); "3,1"/"3,k" two-way
    mixed, consistency (ICC(C,1)/ICC(C,k)). Forms "*,k" are the reliability of the mean of
    the k raters. Values, F tests and confidence intervals follow Shrout & Fleiss (1979) and
    McGraw & Wong (1996), as in ``pingouin.intraclass_corr``.

    If the raters agree exactly (no within-target variance, up to a relative 1e-12) the
    result is value 1, CI (1, 1), F = inf, p = 0 for every form. The interval of forms "2,*"
    uses Satterthwaite's approximate degrees of freedom; for negative ICCs it can be
    degenerate. When a coefficient or its interval has no finite value (no between-target
    variance; for "2,k" also ``MSB + (MSJ - MSE) / n`` not above 1e-8 of
    ``MSB + (MSJ + MSE) / n``) an error is raised instead.

    Args:
        x: ``(n_targets, k_raters)`` ratings, any unit (the ICC is unit-free).
        form: one of :data:`ICC_FORMS`.
        alpha: 1 - confidence level of the interval (0.05 gives 95 %).

    Returns:
        :class:`IccResult`.

    Raises:
        UnknownNameError: ``form`` is not one of :data:`ICC_FORMS`.
        ShapeError: ``x`` is not 2-D.
        OlearmError: non-finite values, fewer than 2 targets or raters, ``alpha`` outside
            (0, 1), or an ICC that is undefined (e.g. all ratings equal).
    """
    if form not in ICC_FORMS:
        raise UnknownNameError("ICC form", form, ICC_FORMS)
    if not 0.0 < alpha < 1.0:
        raise OlearmError(f"alpha must be in (0, 1), got {alpha}")
    arr = finite_array(x, "x", (2,))
    n, k = arr.shape
    if n < 2 or k < 2:
        raise ShapeError("x", "(n_targets >= 2, k_raters >= 2)", arr.shape)
    msb, msj, mse, msw = _mean_squares(arr)
    df2_exact = n * (k - 1) if form[0] == "1" else (n - 1) * (k - 1)
    if msb > 0.0 and mse == 0.0 and msj == 0.0:
        return IccResult(form, 1.0, (1.0, 1.0), float("inf"), n - 1, df2_exact, 0.0, n, k, alpha)
    with np.errstate(all="ignore"):
        value, ci, f, df2 = _icc_values(form, msb, msj, mse, msw, n, k, alpha)
        p = float(_sps.fdtrc(n - 1, df2, f))
    numbers = (value, *ci, p)
    if not all(np.isfinite(numbers)) or np.isnan(f):
        raise OlearmError(
            f"ICC({form}) is undefined for these data (mean squares: between targets {msb:.3g}, "
            f"between raters {msj:.3g}, error {mse:.3g}); the between-target variance is zero "
            "or too small"
        )
    return IccResult(
        form, float(value), (float(ci[0]), float(ci[1])), float(f), n - 1, df2, p, n, k, alpha
    )
