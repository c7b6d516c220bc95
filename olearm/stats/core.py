"""Statistics of the paper's §V: repeatability, reliability (ICC), validity, range of motion.

Every function here is unit-agnostic: it returns results in the unit of its input (radians in
the library, by the project rule; degrees if you pass degrees). The intraclass correlation is
dimensionless and invariant to the unit. Only :mod:`olearm.stats.study` converts to and from
degrees.

Data layout used throughout:

* a *trial* is an ``(n_samples, n_joints)`` array (or ``(n_samples,)`` for one joint);
* a *block* (one subject's data, the paper's "data block") is an
  ``(n_trials, n_points, n_joints)`` array of time-normalised trials, see :func:`stack_trials`;
* a study is a sequence of blocks, one per subject (or one ``(n_subjects, n_trials, n_points,
  n_joints)`` array).

Missing values (NaN, inf), wrong shapes, too few trials or subjects raise
:class:`~olearm.errors.OlearmError` (:class:`~olearm.errors.ShapeError` for shapes); no
function returns NaN.

See ``docs/stats.md`` for how equations 12-13 of Nguyen et al. (2009) are read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from olearm.errors import OlearmError, ShapeError, UnknownNameError
from olearm.stats.intraclass import ICC_FORMS, finite_array, icc

__all__ = [
    "PAIRINGS",
    "Agreement",
    "Reliability",
    "Repeatability",
    "agreement",
    "range_of_motion",
    "reliability",
    "repeatability",
]

PAIRINGS = ("between", "within")
"""How :func:`reliability` pairs trials: the paper's "between" subjects, or "within" one."""

FloatArray = NDArray[np.float64]
Seed = int | np.random.Generator

_EXACT_TOL = 1e-12
_DEN_TOL = 1e-8


@dataclass(frozen=True)
class Repeatability:
    """Repeatability of trial averages (Nguyen et al. 2009, eqs. 12-13 and Fig. 9).

    Values are in the unit of the input.

    Attributes:
        trial_means: ``(n_subjects, n_trials, n_joints)``; the paper's X̄_jk for each subject:
            the mean over the time-normalised samples of trial j, joint k.
        ranges: ``(n_subjects, n_joints)``; R_k = max_j X̄_jk - min_j X̄_jk per subject.
        sds: ``(n_subjects, n_joints)``; standard deviation of X̄_jk over the trials j.
        subject_range: ``(n_subjects,)``; mean of ``ranges`` over joints (Fig. 9 "range").
        subject_sd: ``(n_subjects,)``; mean of ``sds`` over joints (Fig. 9 "SD").
        joint_range: ``(n_joints,)``; mean of ``ranges`` over subjects.
        joint_sd: ``(n_joints,)``; mean of ``sds`` over subjects.
        average_range: mean of ``ranges`` over subjects and joints (paper: 2.819°).
        average_sd: mean of ``sds`` over subjects and joints (paper: 0.697°).
        ddof: delta degrees of freedom used for ``sds``.
    """

    trial_means: FloatArray
    ranges: FloatArray
    sds: FloatArray
    subject_range: FloatArray
    subject_sd: FloatArray
    joint_range: FloatArray
    joint_sd: FloatArray
    average_range: float
    average_sd: float
    ddof: int = 1


@dataclass(frozen=True)
class Reliability:
    """The paper's ICC procedure (§V.B.2), repeated draws per joint.

    Attributes:
        form: ICC form used, one of :data:`ICC_FORMS`.
        pairing: "between" or "within", see :func:`reliability`.
        values: ``(n_joints, n_repeats)`` ICC of each draw.
        picks: ``(n_joints, n_repeats, 2, 2)`` integer indices; ``picks[k, r, m]`` is
            ``(block, trial)`` of the m-th of the two trials compared in draw r of joint k.
        mean: ``(n_joints,)`` mean ICC over draws.
        sd: ``(n_joints,)`` standard deviation (ddof 1) over draws.
        overall_mean: mean of all ``values`` (equals the mean of ``mean``).
        overall_sd: standard deviation (ddof 1) of all ``values`` pooled.
    """

    form: str
    pairing: str
    values: FloatArray
    picks: NDArray[np.int64]
    mean: FloatArray
    sd: FloatArray
    overall_mean: float
    overall_sd: float


@dataclass(frozen=True)
class Agreement:
    """Validity of an estimate against a reference, per joint.

    All arrays have shape ``(n_joints,)``; values other than ``r`` are in the input unit.

    Attributes:
        r: Pearson correlation coefficient.
        rmse: root mean square of ``estimate - reference``.
        bias: mean of ``estimate - reference``.
        sd_diff: standard deviation (ddof 1) of ``estimate - reference``.
        loa_low: Bland-Altman lower 95 % limit of agreement, ``bias - 1.96 sd_diff``.
        loa_high: Bland-Altman upper 95 % limit of agreement, ``bias + 1.96 sd_diff``.
        n_samples: number of paired samples.
    """

    r: FloatArray
    rmse: FloatArray
    bias: FloatArray
    sd_diff: FloatArray
    loa_low: FloatArray
    loa_high: FloatArray
    n_samples: int


def _blocks(blocks: Sequence[ArrayLike] | ArrayLike, name: str) -> list[FloatArray]:
    if isinstance(blocks, np.ndarray) and blocks.ndim != 4:
        raise ShapeError(name, "(n_subjects, n_trials, n_points, n_joints)", blocks.shape)
    seq = list(blocks)  # type: ignore[arg-type]
    if not seq:
        raise OlearmError(f"{name}: no subjects")
    out = [finite_array(b, f"{name}[{s}]", (3,)) for s, b in enumerate(seq)]
    tails = {b.shape[1:] for b in out}
    if len(tails) > 1:
        got = ", ".join(f"{name}[{s}]: {b.shape}" for s, b in enumerate(out))
        raise OlearmError(
            f"{name}: blocks differ in (n_points, n_joints) ({got}); time-normalise every "
            "trial to the same number of points"
        )
    for s, b in enumerate(out):
        if b.shape[0] == 0 or b.shape[1] == 0 or b.shape[2] == 0:
            raise ShapeError(f"{name}[{s}]", "(n_trials>0, n_points>0, n_joints>0)", b.shape)
    return out


def repeatability(blocks: Sequence[ArrayLike] | ArrayLike, ddof: int = 1) -> Repeatability:
    """Range and standard deviation of trial averages, the paper's eqs. 12-13.

    Reading of the equations (the paper's indices are inconsistent, see ``docs/stats.md``):
    for subject s, trial j, joint k, X̄_jk is the mean of the trial's time-normalised samples
    i = 1..N (the paper writes 1/10 Σ_{i=1}^{10} but records 1000 samples per trial);
    R_k = max_j X̄_jk - min_j X̄_jk and SD_k = std_j X̄_jk. Fig. 9 shows, per subject, the mean
    over joints of R_k and of SD_k; the paper's "average range" and "average SD" are the
    means of those over subjects.

    Args:
        blocks: one block per subject, each ``(n_trials, n_points, n_joints)`` (see
            :func:`stack_trials`), any unit; or one ``(n_subjects, n_trials, n_points,
            n_joints)`` array. All subjects need the same number of trials, because the
            expected range grows with the number of trials.
        ddof: delta degrees of freedom of the SD (1: sample SD).

    Returns:
        :class:`Repeatability` in the unit of ``blocks``.

    Raises:
        ShapeError: a block is not 3-D.
        OlearmError: non-finite values, fewer than ``ddof + 1`` (and 2) trials, unequal trial
            counts or different ``(n_points, n_joints)`` between subjects.
    """
    bl = _blocks(blocks, "blocks")
    counts = [b.shape[0] for b in bl]
    if len(set(counts)) > 1:
        raise OlearmError(
            f"blocks: unequal trial counts per subject {counts}; ranges over different numbers "
            "of trials are not comparable, so use the same number of trials for every subject"
        )
    if counts[0] < max(2, ddof + 1):
        raise OlearmError(
            f"blocks: {counts[0]} trial(s) per subject; range and SD need at least "
            f"{max(2, ddof + 1)}"
        )
    means = np.stack([b.mean(axis=1) for b in bl])
    ranges = means.max(axis=1) - means.min(axis=1)
    sds = means.std(axis=1, ddof=ddof)
    return Repeatability(
        trial_means=means,
        ranges=ranges,
        sds=sds,
        subject_range=ranges.mean(axis=1),
        subject_sd=sds.mean(axis=1),
        joint_range=ranges.mean(axis=0),
        joint_sd=sds.mean(axis=0),
        average_range=float(ranges.mean()),
        average_sd=float(sds.mean()),
        ddof=ddof,
    )


def _rng(seed: Seed) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise OlearmError(f"seed must be an int or numpy Generator, got {type(seed).__name__}")
    return np.random.default_rng(int(seed))


def _check_pairing(bl: list[FloatArray], pairing: str) -> None:
    if pairing not in PAIRINGS:
        raise UnknownNameError("pairing", pairing, PAIRINGS)
    if pairing == "between" and len(bl) < 2:
        raise OlearmError(
            f"blocks: the reliability procedure compares 2 different subjects, got {len(bl)}"
        )
    few = [s for s, b in enumerate(bl) if b.shape[0] < 2]
    if pairing == "within" and few:
        raise OlearmError(f"blocks {few}: within-subject pairing needs at least 2 trials each")


def _draw(rng: np.random.Generator, sizes: list[int], pairing: str) -> tuple[int, int, int, int]:
    if pairing == "between":
        a, b = (int(v) for v in rng.choice(len(sizes), size=2, replace=False))
        return a, int(rng.integers(sizes[a])), b, int(rng.integers(sizes[b]))
    a = int(rng.integers(len(sizes)))
    ta, tb = (int(v) for v in rng.choice(sizes[a], size=2, replace=False))
    return a, ta, a, tb


def reliability(
    blocks: Sequence[ArrayLike] | ArrayLike,
    n_repeats: int = 20,
    form: str = "2,1",
    seed: Seed = 0,
    pairing: str = "between",
) -> Reliability:
    """The paper's reliability procedure (§V.B.2), reproducibly seeded.

    For each joint and each of ``n_repeats`` draws: pick 2 different blocks (subjects) at
    random, 1 trial at random within each, and compute the ICC between the two trials'
    time-normalised series (targets = the ``n_points`` normalised time samples, raters = the
    two trials). Draws for joint 0 come first, then joint 1, and so on; within a draw the
    generator is called for the two blocks (without replacement), then the first block's
    trial, then the second's. With ``pairing="within"`` (not in the paper) a draw picks one
    block, then 2 different trials of it.

    The default form "2,1" (two-way, absolute agreement, single measure) is our choice: the
    paper does not name its form. Absolute agreement counts an offset between the two trials
    as disagreement, which a test of a wearable sensor's reliability should not hide (form
    "3,1", consistency, ignores such offsets and is never lower when raters differ by a
    constant). Time samples are serially correlated, so the ICC here is descriptive; its F
    test and interval do not apply and are not returned.

    Args:
        blocks: one block per subject, each ``(n_trials_s, n_points, n_joints)``; the trial
            counts may differ between subjects (each trial of a block is equally likely).
        n_repeats: draws per joint, at least 2 (paper: 20).
        form: ICC form, one of :data:`ICC_FORMS`.
        seed: integer seed for ``numpy.random.default_rng`` or a ``Generator`` to draw from.
        pairing: "between" (the paper: two trials of two different subjects) or "within"
            (two different trials of one subject).

    Returns:
        :class:`Reliability`.

    Raises:
        UnknownNameError: unknown ``form`` or ``pairing``.
        OlearmError: fewer than 2 blocks ("between") or a block with fewer than 2 trials
            ("within"), ``n_repeats < 2``, non-finite values, bad shapes or an undefined ICC
            in a draw (e.g. a joint that does not move in both trials).
    """
    if form not in ICC_FORMS:
        raise UnknownNameError("ICC form", form, ICC_FORMS)
    bl = _blocks(blocks, "blocks")
    _check_pairing(bl, pairing)
    if n_repeats < 2:
        raise OlearmError(f"n_repeats must be at least 2 (for an SD), got {n_repeats}")
    rng = _rng(seed)
    sizes = [b.shape[0] for b in bl]
    n_joints = bl[0].shape[2]
    values = np.empty((n_joints, n_repeats))
    picks = np.empty((n_joints, n_repeats, 2, 2), dtype=np.int64)
    for k in range(n_joints):
        for r in range(n_repeats):
            a, ta, b, tb = _draw(rng, sizes, pairing)
            picks[k, r] = ((a, ta), (b, tb))
            pair = np.column_stack([bl[a][ta, :, k], bl[b][tb, :, k]])
            try:
                values[k, r] = icc(pair, form).value
            except OlearmError as exc:
                raise OlearmError(
                    f"joint {k}, draw {r} (block {a} trial {ta} vs block {b} trial {tb}): {exc}"
                ) from exc
    return Reliability(
        form=form,
        pairing=pairing,
        values=values,
        picks=picks,
        mean=values.mean(axis=1),
        sd=values.std(axis=1, ddof=1),
        overall_mean=float(values.mean()),
        overall_sd=float(values.std(ddof=1)),
    )


def agreement(estimate: ArrayLike, reference: ArrayLike) -> Agreement:
    """Validity of an estimate against a reference: Pearson r, RMSE, bias, Bland-Altman.

    Args:
        estimate: ``(n_samples,)`` or ``(n_samples, n_joints)``, any unit.
        reference: same shape and unit as ``estimate``, sample-aligned.

    Returns:
        :class:`Agreement` with per-joint arrays (``(1,)`` for 1-D input), in the input unit.

    Raises:
        ShapeError: the arrays are not 1-D/2-D or differ in shape.
        OlearmError: fewer than 3 samples, non-finite values, or a constant series (r
            undefined).
    """
    est = finite_array(estimate, "estimate", (1, 2))
    ref = finite_array(reference, "reference", (1, 2))
    if est.shape != ref.shape:
        raise ShapeError("reference", f"{est.shape} (same as estimate)", ref.shape)
    if est.ndim == 1:
        est, ref = est[:, None], ref[:, None]
    n = est.shape[0]
    if n < 3:
        raise OlearmError(f"estimate: needs at least 3 paired samples, got {n}")
    de, dr = est - est.mean(axis=0), ref - ref.mean(axis=0)
    se, sr = np.sqrt((de**2).sum(axis=0)), np.sqrt((dr**2).sum(axis=0))
    flat = [j for j in range(est.shape[1]) if se[j] == 0.0 or sr[j] == 0.0]
    if flat:
        raise OlearmError(f"joint(s) {flat}: estimate or reference is constant, r is undefined")
    r = np.clip((de * dr).sum(axis=0) / (se * sr), -1.0, 1.0)
    diff = est - ref
    bias = diff.mean(axis=0)
    sd = diff.std(axis=0, ddof=1)
    return Agreement(
        r=r,
        rmse=np.sqrt((diff**2).mean(axis=0)),
        bias=bias,
        sd_diff=sd,
        loa_low=bias - 1.96 * sd,
        loa_high=bias + 1.96 * sd,
        n_samples=n,
    )


def range_of_motion(x: ArrayLike) -> FloatArray:
    """Range of motion, max - min over time.

    Args:
        x: a trial ``(n_samples,)`` or ``(n_samples, n_joints)``, or a block
            ``(n_trials, n_samples, n_joints)``, any unit.

    Returns:
        ``()`` for 1-D input, ``(n_joints,)`` for a trial, ``(n_trials, n_joints)`` for a
        block; always >= 0, in the input unit.

    Raises:
        ShapeError: ``x`` is not 1-, 2- or 3-D or has no samples.
        OlearmError: non-finite values.
    """
    arr = finite_array(x, "x", (1, 2, 3))
    axis = 0 if arr.ndim == 1 else -2
    if arr.shape[axis] == 0:
        raise ShapeError("x", "at least one sample", arr.shape)
    return np.ptp(arr, axis=axis)
