"""The EKF's start: a static fit of the joint angles to the first sample, with its
covariance (what a sample at rest can and cannot see)."""

from __future__ import annotations

import numpy as np

from olearm.arm.model import ArmModel
from olearm.estimation.filter_model import FilterModel

__all__ = ["initial_fit"]


def initial_fit(fm: FilterModel, z: np.ndarray, arm: ArmModel) -> tuple[np.ndarray, np.ndarray]:
    """Static Gauss-Newton fit of q to the first sample (v = a = 0), and its covariance.

    Args:
        fm: the filter model (its noise, prior and sensor model are used).
        z: the stacked sensor readings (n_rows,): OLE angles [rad] and specific forces
            [m/s²], NaN where absent or not to be used.
        arm: the arm model.

    Returns:
        q [rad] (nq,) and its covariance [rad²] (nq, nq).

    The fit carries the filter's own neutral-pose prior, so a joint that gravity cannot
    see in the first sample (shoulder rotation with the arm hanging, where it turns every
    module about the vertical) stays at the prior with the prior's uncertainty instead of
    wherever the iterations left it. Starts from shoulder elevation 20°, and again from 90°
    unless the first fit is already as good as the noise allows; the lower cost wins.
    """
    nq = arm.nq
    z_ole = z[fm.ole_rows]
    f = z[fm.accel_rows].reshape(-1, 3)
    ole_ok = np.isfinite(z_ole)
    acc_ok = np.repeat(np.all(np.isfinite(f), axis=1), 3)
    fz = f.ravel()
    eye = np.eye(nq)
    w_acc = 1.0 / np.sqrt(fm.R[fm.accel_rows][acc_ok])
    w_ole = 1.0 / np.sqrt(fm.R[fm.ole_rows][ole_ok])
    w_pri = 1.0 / fm.prior_sd
    zeros = np.zeros(nq)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for elev_deg in (20.0, 90.0):
        q = fm.prior_mean.copy()
        q[fm.ole_idx[ole_ok]] = z_ole[ole_ok]
        q[arm.joint_index("shoulder_elevation")] = np.deg2rad(elev_deg)
        q = arm.clip(q)
        for _ in range(30):
            h, H = fm.sm.specific_force_jacobian(q, zeros, zeros)
            A = np.vstack(
                [
                    H[acc_ok, :nq] * w_acc[:, None],
                    eye[fm.ole_idx[ole_ok]] * w_ole[:, None],
                    eye * w_pri[:, None],
                ]
            )
            b = np.concatenate(
                [
                    (fz - h)[acc_ok] * w_acc,
                    (z_ole[ole_ok] - q[fm.ole_idx[ole_ok]]) * w_ole,
                    (fm.prior_mean - q) * w_pri,
                ]
            )
            dq = np.linalg.lstsq(A, b, rcond=None)[0]
            q_new = arm.clip(q + np.clip(dq, -0.5, 0.5))
            step = float(np.max(np.abs(q_new - q)))  # a joint held at its limit stops here
            q = q_new
            if step < 1e-7:
                break
        cost = float(b @ b)
        if best is None or cost < best[0]:
            best = (cost, q, np.linalg.inv(A.T @ A))
        if cost < b.size + 3.0 * np.sqrt(2.0 * b.size):  # a fit as good as the noise: done
            break
    assert best is not None
    return best[1], best[2]
