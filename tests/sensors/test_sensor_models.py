"""OLE (eqs. 1-3) and accelerometer (eq. 4, counts) models."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from olearm import OlearmError, ShapeError
from olearm.sensors import AccelErrors, AccelSpec, OleSensor, ScaleFactorTable, pitch_roll


def _table() -> ScaleFactorTable:
    alpha = np.deg2rad([0.0, 30.0, 60.0, 90.0, 120.0])
    dx = np.array([0.0, 0.0120, 0.0265, 0.0420, 0.0560])
    return ScaleFactorTable(alpha, dx, radius_m=0.025)


def test_eq1_without_table() -> None:
    ole = OleSensor(radius_m=0.025, mm_per_count=0.02, zero_count=100)
    # 90 deg of a 25 mm radius joint = 39.2699 mm = 1963.495 counts
    exact = 100 + 0.025 * (np.pi / 2) / 0.02e-3
    assert float(ole.counts_to_angle(exact)) == pytest.approx(np.pi / 2, rel=1e-12)
    assert int(ole.angle_to_counts(np.pi / 2)) == 100 + 1963


def test_eq3_scale_factors() -> None:
    t = _table()
    sf = t.scale_factors
    expected = np.deg2rad([30, 60, 90, 120]) * 0.025 / np.array([0.0120, 0.0265, 0.0420, 0.0560])
    np.testing.assert_allclose(sf[1:], expected, rtol=1e-12)
    assert sf[0] == pytest.approx(sf[1])  # SF at 0 deg is undefined: taken from its neighbour
    # at the calibration points, eq. 2 returns the calibration angles exactly
    np.testing.assert_allclose(t.angle(t.dx_c), t.alpha_c, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.floats(-20.0, 140.0))
def test_ole_round_trip_angle_displacement(alpha_deg: float) -> None:
    t = _table()
    a = np.deg2rad(alpha_deg)
    assert float(t.angle(t.displacement(a))) == pytest.approx(a, abs=1e-10)


@settings(max_examples=100, deadline=None)
@given(st.integers(-3000, 3000))
def test_ole_round_trip_counts(counts: int) -> None:
    ole = OleSensor(0.025, 0.02, zero_count=-37, table=_table())
    with pytest.warns(UserWarning) if not (0 <= (counts + 37) * 0.02e-3 <= 0.056) else _nowarn():
        a = ole.counts_to_angle(counts)
    assert int(ole.angle_to_counts(a)) == counts


class _nowarn:
    def __enter__(self) -> None:
        import warnings

        self._c = warnings.catch_warnings()
        self._c.__enter__()
        warnings.simplefilter("error")

    def __exit__(self, *exc: object) -> None:
        self._c.__exit__(*exc)


def test_table_interpolation_is_monotonic() -> None:
    t = _table()
    dx = np.linspace(-0.01, 0.07, 400)
    assert np.all(np.diff(t.angle(dx)) > 0)


def test_bad_tables() -> None:
    with pytest.raises(OlearmError, match="strictly increasing"):
        ScaleFactorTable(np.deg2rad([0, 30, 20]), np.array([0, 0.01, 0.02]), 0.025)
    with pytest.raises(OlearmError, match=">= 2 matching"):
        ScaleFactorTable(np.array([0.1]), np.array([0.01]), 0.025)
    with pytest.raises(OlearmError, match="non-finite"):
        ScaleFactorTable(np.array([0.0, np.nan]), np.array([0.0, 0.01]), 0.025)
    with pytest.raises(OlearmError, match="radius"):
        OleSensor(radius_m=0.0)


def test_accel_counts_and_saturation() -> None:
    spec = AccelSpec()
    assert (spec.min_count, spec.max_count) == (-2048, 2047)
    c = spec.g_to_counts(np.array([1.0, -0.5, 3.0, -2.5]))
    np.testing.assert_array_equal(c, [1024, -512, 2047, -2048])
    np.testing.assert_array_equal(spec.saturated(c), [False, False, True, True])
    np.testing.assert_allclose(spec.counts_to_g(c[:2]), [1.0, -0.5])


def test_accel_errors_round_trip() -> None:
    rng = np.random.default_rng(1)
    e = AccelErrors(
        rng.normal(0, 0.02, 3),
        1 + rng.normal(0, 0.02, 3),
        np.eye(3) + 0.01 * rng.normal(size=(3, 3)),
    )
    f = rng.normal(0, 1, (50, 3))
    np.testing.assert_allclose(e.correct(e.apply(f)), f, atol=1e-12)
    with pytest.raises(ShapeError, match="bias_g"):
        AccelErrors(bias_g=np.zeros(2))


def test_eq4_pitch_roll() -> None:
    th, ph = np.deg2rad(30.0), np.deg2rad(-20.0)
    f = np.array([np.cos(th) * np.cos(ph), np.cos(th) * np.sin(ph), np.sin(th)])
    p, r = pitch_roll(f)
    assert float(p) == pytest.approx(th) and float(r) == pytest.approx(ph)
    # its weaknesses, kept on purpose: up and down look the same; roll undefined at 90 deg
    p_up, r_up = pitch_roll(f * np.array([-1, 1, 1]))
    assert float(p_up) == pytest.approx(th) and float(r_up) == pytest.approx(ph)
    p90, r90 = pitch_roll(np.array([0.0, 0.3, 1.0]))
    assert float(p90) == pytest.approx(np.pi / 2) and float(r90) == 0.0
    with pytest.raises(ShapeError):
        pitch_roll(np.zeros(2))
