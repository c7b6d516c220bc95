"""Tests of olearm.stats against independent computations (pingouin, scipy, published values)."""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np
import pytest
import scipy.stats
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from olearm.errors import OlearmError, ShapeError, UnknownNameError
from olearm.stats.core import agreement, range_of_motion, reliability, repeatability
from olearm.stats.intraclass import ICC_FORMS, icc
from olearm.stats.normalise import stack_trials, time_normalise

PINGOUIN_NAMES = {
    "1,1": "ICC(1,1)",
    "2,1": "ICC(A,1)",
    "3,1": "ICC(C,1)",
    "1,k": "ICC(1,k)",
    "2,k": "ICC(A,k)",
    "3,k": "ICC(C,k)",
}
SHROUT_FLEISS = np.array(
    [[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8], [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]], float
)
SHROUT_FLEISS_PUBLISHED = {
    "1,1": 0.17,
    "2,1": 0.29,
    "3,1": 0.71,
    "1,k": 0.44,
    "2,k": 0.62,
    "3,k": 0.91,
}
FAST = settings(max_examples=int(os.environ.get("OLEARM_HYPOTHESIS_EXAMPLES", "40")), deadline=None)


def _pingouin(x: np.ndarray) -> Any:
    pd = pytest.importorskip("pandas")
    pg = pytest.importorskip("pingouin")
    n, k = x.shape
    long = pd.DataFrame(
        {"target": np.repeat(np.arange(n), k), "rater": np.tile(np.arange(k), n), "y": x.ravel()}
    )
    saved = dict(pg.options)
    pg.options.update({"round": None, "round.column.CI95": None})
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The inplace keyword")
            return pg.intraclass_corr(long, "target", "rater", "y").set_index("Type")
    finally:
        pg.options.clear()
        pg.options.update(saved)


def _ratings(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    true = rng.normal(0.0, 2.0, size=(n, 1))
    bias = rng.normal(0.0, 0.5, size=(1, k))
    return true + bias + rng.normal(0.0, 1.0, size=(n, k))


# ---------------------------------------------------------------- ICC


@pytest.mark.parametrize(("seed", "n", "k"), [(0, 6, 2), (1, 20, 3), (2, 40, 5), (3, 15, 4)])
@pytest.mark.parametrize("form", ICC_FORMS)
def test_icc_matches_pingouin(seed: int, n: int, k: int, form: str) -> None:
    x = _ratings(np.random.default_rng(seed), n, k)
    ref = _pingouin(x).loc[PINGOUIN_NAMES[form]]
    got = icc(x, form)
    assert got.value == pytest.approx(ref["ICC"], abs=1e-10)
    assert got.ci == pytest.approx(tuple(ref["CI95"]), abs=1e-10)
    assert got.f == pytest.approx(ref["F"], rel=1e-10)
    assert (got.df1, got.df2) == (ref["df1"], ref["df2"])
    assert got.p == pytest.approx(ref["pval"], rel=1e-8, abs=1e-300)
    assert (got.n, got.k, got.form) == (n, k, form)


@pytest.mark.parametrize("form", ICC_FORMS)
def test_icc_shrout_fleiss_table2(form: str) -> None:
    assert icc(SHROUT_FLEISS, form).value == pytest.approx(SHROUT_FLEISS_PUBLISHED[form], abs=0.01)


def test_icc_default_form_is_3_1() -> None:
    assert icc(SHROUT_FLEISS).form == "3,1"


def test_icc_result_is_frozen() -> None:
    res = icc(SHROUT_FLEISS)
    with pytest.raises(AttributeError):
        res.value = 0.0  # type: ignore[misc]


def test_icc_alpha_changes_interval_width() -> None:
    wide = icc(SHROUT_FLEISS, "3,1", alpha=0.01).ci
    narrow = icc(SHROUT_FLEISS, "3,1", alpha=0.2).ci
    assert wide[0] < narrow[0] < narrow[1] < wide[1]


ratings = arrays(
    np.float64,
    st.tuples(st.integers(3, 12), st.integers(2, 5)),
    elements=st.floats(-100, 100, allow_nan=False, width=64),
)


def _spread(x: np.ndarray) -> bool:
    centred = x - x.mean(axis=1, keepdims=True) - x.mean(axis=0) + x.mean()
    return bool(np.ptp(x.mean(axis=1)) > 1e-3 and np.abs(centred).max() > 1e-3)


@FAST
@given(x=ratings, data=st.data())
def test_icc_3_1_invariant_to_rater_offsets(x: np.ndarray, data: st.DataObject) -> None:
    assume(_spread(x))
    offsets = np.array(
        data.draw(st.lists(st.floats(-50, 50), min_size=x.shape[1], max_size=x.shape[1]))
    )
    a, b = icc(x, "3,1"), icc(x + offsets, "3,1")
    assert b.value == pytest.approx(a.value, abs=1e-8)
    assert b.ci == pytest.approx(a.ci, abs=1e-8)


@FAST
@given(x=ratings, scale=st.floats(0.01, 100), shift=st.floats(-100, 100))
def test_icc_invariant_to_unit_change(x: np.ndarray, scale: float, shift: float) -> None:
    assume(_spread(x))
    for form in ICC_FORMS:
        try:
            a, b = icc(x, form), icc(scale * x + shift, form)
        except OlearmError:
            assert form[0] == "2"
            continue
        assert b.value == pytest.approx(a.value, rel=1e-6, abs=1e-8)


@FAST
@given(
    col=arrays(np.float64, st.integers(3, 30), elements=st.floats(-100, 100)),
    k=st.integers(2, 5),
)
def test_icc_of_identical_raters_is_one(col: np.ndarray, k: int) -> None:
    assume(np.ptp(col) > 1e-6)
    x = np.column_stack([col] * k)
    for form in ICC_FORMS:
        res = icc(x, form)
        assert res.value == pytest.approx(1.0, abs=1e-12)
        assert res.ci == pytest.approx((1.0, 1.0), abs=1e-12)


@FAST
@given(x=ratings)
def test_icc_at_most_one_and_inside_exact_interval(x: np.ndarray) -> None:
    assume(_spread(x))
    for form in ICC_FORMS:
        try:
            res = icc(x, form)
        except OlearmError:
            assert form[0] == "2"
            continue
        assert res.value <= 1.0 + 1e-12
        assert 0.0 <= res.p <= 1.0
        if form[0] != "2":
            assert res.ci[0] - 1e-9 <= res.value <= res.ci[1] + 1e-9


def test_icc_errors() -> None:
    with pytest.raises(UnknownNameError, match="unknown ICC form '4,1'"):
        icc(SHROUT_FLEISS, "4,1")
    with pytest.raises(ShapeError, match="expected shape 2-D"):
        icc(np.arange(5.0))
    with pytest.raises(ShapeError, match="k_raters >= 2"):
        icc(np.ones((5, 1)))
    x = SHROUT_FLEISS.copy()
    x[2, 1] = np.nan
    with pytest.raises(OlearmError, match="1 non-finite value"):
        icc(x)
    with pytest.raises(OlearmError, match=r"ICC\(3,1\) is undefined"):
        icc(np.ones((5, 3)))
    with pytest.raises(OlearmError, match="alpha"):
        icc(SHROUT_FLEISS, alpha=1.5)


# ---------------------------------------------------------------- time normalisation


def test_time_normalise_linear_signal_is_exact() -> None:
    x = np.column_stack([np.linspace(0, 1, 37), np.linspace(5, -5, 37)])
    out = time_normalise(x, 1000)
    assert out.shape == (1000, 2)
    np.testing.assert_allclose(out[:, 0], np.linspace(0, 1, 1000), atol=1e-12)
    np.testing.assert_allclose(out[:, 1], np.linspace(5, -5, 1000), atol=1e-12)


def test_time_normalise_uses_sample_times() -> None:
    t = np.array([0.0, 0.1, 0.3, 1.0])
    out = time_normalise(2.0 * t, 11, t=t)
    np.testing.assert_allclose(out, np.linspace(0.0, 2.0, 11), atol=1e-12)


def test_time_normalise_errors() -> None:
    with pytest.raises(OlearmError, match="at least 2 samples"):
        time_normalise(np.ones((1, 3)))
    with pytest.raises(OlearmError, match="strictly increasing"):
        time_normalise(np.ones(3), t=[0.0, 0.0, 1.0])
    with pytest.raises(ShapeError, match="trial"):
        time_normalise(np.ones((2, 2, 2)))
    with pytest.raises(OlearmError, match="n_points"):
        time_normalise(np.ones(3), 1)


def test_stack_trials_of_unequal_length() -> None:
    block = stack_trials([np.ones((10, 3)), np.zeros((25, 3))], n_points=50)
    assert block.shape == (2, 50, 3)
    with pytest.raises(OlearmError, match="different numbers of joints"):
        stack_trials([np.ones((10, 3)), np.ones((10, 2))])
    with pytest.raises(OlearmError, match="empty"):
        stack_trials([])


# ---------------------------------------------------------------- repeatability


def _offset_study(rng: np.random.Generator, n_subjects: int, n_trials: int, n_joints: int):
    template = np.sin(np.linspace(0, np.pi, 200))[:, None] * np.arange(1, n_joints + 1)
    offsets = rng.normal(0.0, 0.7, size=(n_subjects, n_trials, n_joints))
    blocks = template[None, None] + offsets[:, :, None, :]
    return blocks, offsets, template.mean(axis=0)


def test_repeatability_of_known_offsets() -> None:
    blocks, offsets, tmean = _offset_study(np.random.default_rng(7), 5, 10, 4)
    rep = repeatability(blocks)
    np.testing.assert_allclose(rep.trial_means, offsets + tmean, atol=1e-12)
    np.testing.assert_allclose(rep.ranges, np.ptp(offsets, axis=1), atol=1e-12)
    np.testing.assert_allclose(rep.sds, offsets.std(axis=1, ddof=1), atol=1e-12)
    np.testing.assert_allclose(rep.subject_range, np.ptp(offsets, axis=1).mean(axis=1), atol=1e-12)
    np.testing.assert_allclose(rep.joint_sd, offsets.std(axis=1, ddof=1).mean(axis=0), atol=1e-12)
    assert rep.average_range == pytest.approx(np.ptp(offsets, axis=1).mean(), abs=1e-12)
    assert rep.average_sd == pytest.approx(offsets.std(axis=1, ddof=1).mean(), abs=1e-12)


def test_repeatability_list_equals_array_and_ddof() -> None:
    blocks, offsets, _ = _offset_study(np.random.default_rng(8), 3, 4, 2)
    a, b = repeatability(blocks), repeatability(list(blocks))
    np.testing.assert_array_equal(a.ranges, b.ranges)
    pop = repeatability(blocks, ddof=0)
    np.testing.assert_allclose(pop.sds, offsets.std(axis=1), atol=1e-12)


@FAST
@given(
    x=arrays(
        np.float64,
        st.tuples(st.integers(1, 3), st.integers(2, 4), st.integers(2, 6), st.integers(1, 3)),
        elements=st.floats(-1e3, 1e3),
    )
)
def test_repeatability_nonnegative(x: np.ndarray) -> None:
    rep = repeatability(x)
    assert np.all(rep.ranges >= 0.0)
    assert np.all(rep.sds >= 0.0)
    assert np.all(rep.ranges + 1e-9 >= rep.sds)


def test_repeatability_errors() -> None:
    with pytest.raises(OlearmError, match="unequal trial counts"):
        repeatability([np.ones((3, 5, 2)), np.ones((4, 5, 2))])
    with pytest.raises(OlearmError, match="1 trial"):
        repeatability([np.ones((1, 5, 2))])
    with pytest.raises(ShapeError, match="n_subjects, n_trials, n_points, n_joints"):
        repeatability(np.ones((3, 5, 2)))
    with pytest.raises(ShapeError, match=r"blocks\[0\]"):
        repeatability([np.ones((3, 5))])
    with pytest.raises(OlearmError, match="differ in"):
        repeatability([np.ones((3, 5, 2)), np.ones((3, 6, 2))])
    x = np.ones((2, 3, 5, 2))
    x[1, 2, 3, 0] = np.nan
    with pytest.raises(OlearmError, match="non-finite"):
        repeatability(x)
    with pytest.raises(OlearmError, match="no subjects"):
        repeatability([])


# ---------------------------------------------------------------- reliability procedure


def _motion_blocks(seed: int, n_subjects: int = 5, n_trials: int = 10, n_joints: int = 4):
    rng = np.random.default_rng(seed)
    u = np.linspace(0, 1, 300)
    shape = np.sin(np.pi * u)[:, None] * np.linspace(20, 80, n_joints)
    noise = rng.normal(0, 2.0, size=(n_subjects, n_trials, u.size, n_joints))
    offset = rng.normal(0, 3.0, size=(n_subjects, n_trials, 1, n_joints))
    return shape + noise + offset


def test_reliability_seeded_reproducible() -> None:
    blocks = _motion_blocks(0)
    a = reliability(blocks, seed=3)
    b = reliability(blocks, seed=3)
    c = reliability(blocks, seed=4)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.picks, b.picks)
    assert not np.array_equal(a.picks, c.picks)
    assert not np.array_equal(a.values, c.values)
    d = reliability(blocks, seed=np.random.default_rng(3))
    np.testing.assert_array_equal(a.values, d.values)


def test_reliability_values_are_icc_of_the_picks() -> None:
    blocks = _motion_blocks(1, n_subjects=4, n_trials=3, n_joints=2)
    rel = reliability(blocks, n_repeats=6, form="3,1", seed=0)
    assert rel.values.shape == (2, 6) and rel.picks.shape == (2, 6, 2, 2)
    for k in range(2):
        for r in range(6):
            (a, ta), (b, tb) = rel.picks[k, r]
            assert a != b
            pair = np.column_stack([blocks[a, ta, :, k], blocks[b, tb, :, k]])
            assert rel.values[k, r] == pytest.approx(icc(pair, "3,1").value, abs=1e-14)
    np.testing.assert_allclose(rel.mean, rel.values.mean(axis=1))
    np.testing.assert_allclose(rel.sd, rel.values.std(axis=1, ddof=1))
    assert rel.overall_mean == pytest.approx(rel.mean.mean())
    assert rel.overall_sd == pytest.approx(rel.values.std(ddof=1))


def test_reliability_draws_cover_blocks_and_trials() -> None:
    blocks = _motion_blocks(2, n_subjects=3, n_trials=4, n_joints=1)
    rel = reliability(blocks, n_repeats=200, seed=0)
    assert set(rel.picks[..., 0].ravel()) == {0, 1, 2}
    assert set(rel.picks[..., 1].ravel()) == {0, 1, 2, 3}


def test_reliability_of_identical_trials_is_one() -> None:
    one = _motion_blocks(3, n_subjects=1, n_trials=1)[0, 0]
    blocks = np.broadcast_to(one, (3, 2, *one.shape))
    rel = reliability(blocks, n_repeats=5)
    np.testing.assert_allclose(rel.values, 1.0, atol=1e-12)


def test_reliability_within_pairing() -> None:
    blocks = _motion_blocks(4, n_subjects=2, n_trials=3, n_joints=2)
    rel = reliability(blocks, n_repeats=30, seed=1, pairing="within")
    assert rel.pairing == "within"
    assert np.all(rel.picks[..., 0, 0] == rel.picks[..., 1, 0])
    assert np.all(rel.picks[..., 0, 1] != rel.picks[..., 1, 1])
    single = reliability(blocks[:1], n_repeats=3, pairing="within")
    assert np.all(single.picks[..., 0] == 0)


def test_reliability_errors() -> None:
    blocks = _motion_blocks(5, n_subjects=2, n_trials=2, n_joints=1)
    with pytest.raises(OlearmError, match="2 different subjects, got 1"):
        reliability(blocks[:1])
    with pytest.raises(OlearmError, match="n_repeats"):
        reliability(blocks, n_repeats=1)
    with pytest.raises(UnknownNameError, match="pairing"):
        reliability(blocks, pairing="across")
    with pytest.raises(UnknownNameError, match="ICC form"):
        reliability(blocks, form="A,1")
    with pytest.raises(OlearmError, match="at least 2 trials"):
        reliability(blocks[:, :1], pairing="within")
    with pytest.raises(OlearmError, match="seed"):
        reliability(blocks, seed="0")  # type: ignore[arg-type]
    flat = np.zeros((2, 2, 50, 1))
    with pytest.raises(OlearmError, match=r"joint 0, draw 0 .*undefined"):
        reliability(flat)


# ---------------------------------------------------------------- validity, ROM


def test_agreement_against_scipy() -> None:
    rng = np.random.default_rng(11)
    ref = np.cumsum(rng.normal(size=(500, 3)), axis=0)
    est = 0.98 * ref + 0.5 + rng.normal(0, 0.3, size=ref.shape)
    res = agreement(est, ref)
    diff = est - ref
    for k in range(3):
        assert res.r[k] == pytest.approx(scipy.stats.pearsonr(est[:, k], ref[:, k])[0], abs=1e-12)
    np.testing.assert_allclose(res.rmse, np.sqrt(np.mean(diff**2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(res.bias, diff.mean(axis=0), rtol=1e-12)
    sd = np.std(diff, axis=0, ddof=1)
    np.testing.assert_allclose(res.loa_low, diff.mean(axis=0) - 1.96 * sd, rtol=1e-12)
    np.testing.assert_allclose(res.loa_high, diff.mean(axis=0) + 1.96 * sd, rtol=1e-12)
    assert res.n_samples == 500


def test_agreement_one_joint_and_errors() -> None:
    x = np.linspace(0, 1, 20)
    res = agreement(x + 0.1, x)
    assert res.r.shape == (1,)
    assert res.r[0] == pytest.approx(1.0) and res.bias[0] == pytest.approx(0.1)
    assert res.rmse[0] == pytest.approx(0.1)
    with pytest.raises(ShapeError, match="reference"):
        agreement(np.ones((10, 2)), np.ones((10, 3)))
    with pytest.raises(OlearmError, match="constant"):
        agreement(np.ones(10), x[:10])
    with pytest.raises(OlearmError, match="at least 3"):
        agreement([1.0, 2.0], [1.0, 2.0])
    with pytest.raises(OlearmError, match="non-finite"):
        agreement([1.0, np.nan, 3.0], [1.0, 2.0, 3.0])


@FAST
@given(
    x=arrays(
        np.float64,
        st.tuples(st.integers(1, 4), st.integers(1, 20), st.integers(1, 4)),
        elements=st.floats(-1e3, 1e3),
    )
)
def test_range_of_motion_block_and_trial(x: np.ndarray) -> None:
    rom = range_of_motion(x)
    assert rom.shape == (x.shape[0], x.shape[2])
    assert np.all(rom >= 0.0)
    np.testing.assert_array_equal(rom, x.max(axis=1) - x.min(axis=1))
    np.testing.assert_array_equal(range_of_motion(x[0]), rom[0])


def test_range_of_motion_errors() -> None:
    assert range_of_motion([1.0, 4.0, -2.0]) == pytest.approx(6.0)
    with pytest.raises(ShapeError):
        range_of_motion(np.ones((2, 2, 2, 2)))
    with pytest.raises(ShapeError, match="at least one sample"):
        range_of_motion(np.ones((0, 3)))
    with pytest.raises(OlearmError, match="non-finite"):
        range_of_motion([1.0, np.inf])
