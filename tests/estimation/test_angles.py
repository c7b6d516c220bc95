"""The one angle-file format: round trips, what it accepts, what it refuses (by line and column)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from olearm import FormatError
from olearm.estimation.angles import read_angles_csv, write_angles_csv

JOINTS = ("shoulder_plane", "elbow_flexion")


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(1, 30),
    seed=st.integers(0, 2**32 - 1),
    with_sd=st.booleans(),
)
def test_round_trip_to_the_written_precision(
    tmp_path: Path, n: int, seed: int, with_sd: bool
) -> None:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.001, 0.1, n))
    q = rng.uniform(-3, 3, (n, 2))
    sd = rng.uniform(0, 0.5, (n, 2)) if with_sd else None
    p = tmp_path / "a.csv"
    write_angles_csv(p, t, JOINTS, q, sd)
    back = read_angles_csv(p)
    assert back.joint_names == JOINTS and back.has_sd == with_sd
    assert back.t is not None
    np.testing.assert_allclose(back.t, t, atol=5e-7)
    np.testing.assert_allclose(back.q, q, atol=np.deg2rad(5e-7))
    if sd is None:
        assert np.isnan(back.q_sd).all()
    else:
        np.testing.assert_allclose(back.q_sd, sd, atol=np.deg2rad(5e-7))


def test_any_column_order_radians_a_bom_and_no_time(tmp_path: Path) -> None:
    p = tmp_path / "a.csv"
    p.write_text(
        "\ufeffelbow_flexion_sd_rad,elbow_flexion,t,wrist_flexion_deg\n0.1,1.0,0,90\n0.2,2.0,1,45\n"
    )
    a = read_angles_csv(p)
    assert a.joint_names == ("elbow_flexion", "wrist_flexion")
    np.testing.assert_allclose(a.q, [[1.0, np.pi / 2], [2.0, np.pi / 4]])
    np.testing.assert_allclose(a.q_sd[:, 0], [0.1, 0.2])
    assert np.isnan(a.q_sd[:, 1]).all()
    (tmp_path / "b.csv").write_text("elbow_flexion_deg\n10\n20\n")
    assert read_angles_csv(tmp_path / "b.csv").t is None


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty file"),
        ("t,elbow_flexion_deg\n", "no data rows"),
        ("t\n0\n", "no joint columns"),
        ("t,elbow_deg,elbow\n0,1,1\n", "duplicate joint column 'elbow'"),
        ("t,t,elbow_deg\n0,0,1\n", "two 't' columns"),
        ("t,elbow_deg,wrist_sd_deg\n0,1,2\n", "SD of 'wrist' without its angle"),
        ("t,elbow_deg\n0,1,2\n", "line 2: 3 fields, the header has 2"),
        ("t,elbow_deg\n0,abc\n", "line 2 field 'elbow_deg': not a number"),
        ("t,elbow_deg\n0,nan\n", "line 2 field 'elbow_deg': missing value"),
        ("t,elbow_deg\n0,1\n0,2\n", "line 3 field 't': times must be strictly increasing"),
    ],
)
def test_bad_files_are_refused_naming_line_and_column(
    tmp_path: Path, text: str, match: str
) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(FormatError, match=match):
        read_angles_csv(p)


def test_an_sd_may_be_nan_but_not_negative(tmp_path: Path) -> None:
    from olearm import OlearmError

    p = tmp_path / "a.csv"
    p.write_text("t,elbow_deg,elbow_sd_deg\n0,1,nan\n1,2,1\n")
    assert np.isnan(read_angles_csv(p).q_sd[0, 0])
    p.write_text("t,elbow_deg,elbow_sd_deg\n0,1,-1\n1,2,1\n")
    with pytest.raises(OlearmError, match="negative"):
        read_angles_csv(p)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.text(alphabet="t,_deg0123456789.-\n elbowsdranNa", max_size=120))
def test_garbage_raises_format_errors_only(tmp_path: Path, text: str) -> None:
    from olearm import OlearmError

    p = tmp_path / "g.csv"
    p.write_text(text)
    try:
        read_angles_csv(p)
    except OlearmError:
        pass
