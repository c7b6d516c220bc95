"""The real-motion benchmark on a small slice: two UE-ADL subjects, two trials each (skipped
where the raw UE_ADLdatabase files are not on this machine)."""

from __future__ import annotations

import numpy as np
import pytest

from olearm.arm.spec import JOINT_NAMES
from olearm.bench.ue_adl_loso import find_source, run_loso

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def loso(tmp_path_factory: pytest.TempPathFactory) -> dict:  # type: ignore[type-arg]
    src = find_source()
    if src is None:
        pytest.skip("the UE_ADLdatabase raw files are not on this machine")
    return run_loso(
        src, methods=("ekf", "paper"), subjects=("ADL001", "ADL005"), trials_per_subject=2
    )


def test_each_subject_is_scored_with_floors_fitted_on_the_other(loso) -> None:  # type: ignore[no-untyped-def]
    assert loso["subjects"] == ["ADL001", "ADL005"] and loso["trials"] == 4
    ekf = loso["methods"]["ekf"]
    folds = ekf["floors_deg_per_fold"]
    assert set(folds) == {"ADL001", "ADL005"} and set(folds["ADL001"]) == set(JOINT_NAMES)
    assert folds["ADL001"] != folds["ADL005"]  # each from the other subject's errors
    for s in ("ADL001", "ADL005"):
        cov = ekf["per_subject"][s]["within_2sd"]
        assert all(0.0 <= v <= 1.0 for v in cov.values())
    seg = ekf["pooled"]["segment_rmse_deg"]
    assert set(seg) == {"upper_arm", "forearm", "hand"}


def test_the_fusion_beats_the_papers_method_on_real_motion(loso) -> None:  # type: ignore[no-untyped-def]
    """On real motion the paper's eq. 4 cannot see the elevation of a hanging arm or the
    pronation; the EKF must, by a wide margin (measured: about 3° against 20°)."""
    ekf = loso["methods"]["ekf"]["pooled"]
    paper = loso["methods"]["paper"]["pooled"]
    assert ekf["rmse_deg_mean"] < 0.5 * paper["rmse_deg_mean"]
    assert ekf["rmse_deg"]["forearm_pronation"] < 10.0 < paper["rmse_deg"]["forearm_pronation"]
    assert np.isfinite(ekf["rmse_deg_mean"]) and ekf["rmse_deg_mean"] < 6.0
