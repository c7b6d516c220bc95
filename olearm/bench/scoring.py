"""Scores of an estimate against truth, pooled over trials: joint RMSE (all and dynamic
samples), the share of errors within ±1σ/±2σ of the reported SD (whether an SD keeps its
promise), segment-orientation RMSE, and the model-mismatch floor that would make a target
share of errors fall within ±2σ."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["TrialErrors", "coverage", "fit_floor", "pooled", "summarize"]


@dataclass(frozen=True)
class TrialErrors:
    """One trial's errors for one method.

    Attributes:
        err: estimate minus truth per sample and joint [rad] (n, nq).
        sd: the reported SDs [rad] (n, nq), or None where the method reports none.
        dynamic: the samples that count as dynamic (n,) bool.
        segment_err: orientation error per sample and segment [rad] (n, n_segments), or
            None when the truth has no measured segment orientations.
        subject: the subject's label.
    """

    err: np.ndarray
    sd: np.ndarray | None
    dynamic: np.ndarray
    segment_err: np.ndarray | None = None
    subject: str = ""


def coverage(err: np.ndarray, sd: np.ndarray, k: float) -> np.ndarray:
    """Share of samples per joint (last axis) with |err| <= k·sd."""
    return np.asarray(np.mean(np.abs(err) <= k * sd, axis=0))


def fit_floor(err: np.ndarray, sd: np.ndarray, target: float) -> np.ndarray:
    """Per joint, the smallest floor f [rad] with |err| <= 2·√(sd² + f²) for a ``target``
    share of the samples (a quantile of what each sample needs: √max(0, err²/4 - sd²))."""
    need = np.sqrt(np.clip(np.square(err) / 4.0 - np.square(sd), 0.0, None))
    return np.asarray(np.quantile(need, target, axis=0, method="higher"))


def pooled(trials: Sequence[TrialErrors]) -> TrialErrors:
    """All trials' samples as one."""
    sds = [t.sd for t in trials]
    segs = [t.segment_err for t in trials]
    return TrialErrors(
        np.concatenate([t.err for t in trials]),
        None if any(s is None for s in sds) else np.concatenate(sds),  # type: ignore[arg-type]
        np.concatenate([t.dynamic for t in trials]),
        None if any(s is None for s in segs) else np.concatenate(segs),  # type: ignore[arg-type]
    )


def _per(names: Sequence[str], values: np.ndarray, deg: bool = True) -> dict[str, float]:
    v = np.rad2deg(values) if deg else values
    return {n: float(x) for n, x in zip(names, v, strict=True)}


def summarize(
    trials: Sequence[TrialErrors],
    joint_names: Sequence[str],
    segment_names: Sequence[str] = (),
    floor: np.ndarray | None = None,
) -> dict[str, object]:
    """RMSE, dynamic RMSE, coverage and segment RMSE of trials pooled.

    Args:
        trials: the trials' errors.
        joint_names: the joints (last axis of ``err``).
        segment_names: the segments of ``segment_err``.
        floor: a model-mismatch floor [rad] (nq,) to add in quadrature to the SDs first.

    Returns:
        ``rmse_deg`` (per joint), ``rmse_deg_mean``, ``rmse_deg_dynamic`` and its mean,
        ``worst_joint``; with SDs ``within_1sd``/``within_2sd`` (per joint, shares) and
        ``sd_deg_median``; with segment errors ``segment_rmse_deg``.
    """
    p = pooled(trials)
    rmse = np.sqrt(np.mean(np.square(p.err), axis=0))
    dyn = p.err[p.dynamic]
    rmse_dyn = np.sqrt(np.mean(np.square(dyn), axis=0)) if dyn.size else np.full(rmse.shape, np.nan)
    out: dict[str, object] = {
        "rmse_deg": _per(joint_names, rmse),
        "rmse_deg_mean": float(np.rad2deg(rmse.mean())),
        "rmse_deg_dynamic": _per(joint_names, rmse_dyn),
        "rmse_deg_dynamic_mean": float(np.rad2deg(np.mean(rmse_dyn))),
        "worst_joint": joint_names[int(np.argmax(rmse))],
        "samples": int(p.err.shape[0]),
        "dynamic_fraction": float(np.mean(p.dynamic)) if p.dynamic.size else 0.0,
    }
    if p.sd is not None:
        sd = p.sd if floor is None else np.sqrt(np.square(p.sd) + np.square(floor))
        out["within_1sd"] = _per(joint_names, coverage(p.err, sd, 1.0), deg=False)
        out["within_2sd"] = _per(joint_names, coverage(p.err, sd, 2.0), deg=False)
        out["sd_deg_median"] = _per(joint_names, np.median(sd, axis=0))
    if p.segment_err is not None and segment_names:
        seg = np.sqrt(np.mean(np.square(p.segment_err), axis=0))
        out["segment_rmse_deg"] = _per(segment_names, seg)
    return out
