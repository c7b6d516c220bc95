"""The accelerometers' measurement model on the arm model, with analytic Jacobians.

State x = [q, v, a] (joint angles [rad], rates [rad/s], accelerations [rad/s²]), and
optionally the root's (thorax's) linear acceleration a_root [m/s², world frame].
Measurements: the OLE joint angles (h = q_j) and, per module, the specific force in the
sensor frame (LOCAL frame of the Pinocchio sensor frame)::

    f = a_lin + ω × v_lin - Rᵀ (g - a_root)

where v_lin, ω and a_lin (the spatial acceleration's linear part) are the frame's LOCAL
velocity and acceleration: a_lin + ω × v_lin is the classical acceleration of the sensor
point. Partial derivatives come from Pinocchio's kinematics derivatives
(``computeForwardKinematicsDerivatives`` once, then ``getFrameAccelerationDerivatives``
per frame), so one kinematics pass gives h(x) and H(x).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from olearm.arm.model import GRAVITY_WORLD, ArmModel
from olearm.arm.rotations import hat
from olearm.arm.spec import SENSOR_FRAMES
from olearm.sensors.specific_force_kernel import accel_measurement_kernel

__all__ = ["SensorModel"]

_LOCAL = pin.ReferenceFrame.LOCAL


def _skew_pair(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The 3x6 matrix [ [w]x, -[v]x ]: maps (dv, dw) to w x dv - v x dw."""
    w0, w1, w2 = w
    v0, v1, v2 = v
    return np.array(
        [
            [0.0, -w2, w1, 0.0, v2, -v1],
            [w2, 0.0, -w0, -v2, 0.0, v0],
            [-w1, w0, 0.0, v1, -v0, 0.0],
        ]
    )


_PAIR_SRC = np.array([0, 2, 1, 0, 5, 4, 2, 0, 0, 5, 0, 3, 1, 0, 0, 4, 3, 0])
_PAIR_SIGN = np.array([0, -1, 1, 0, 1, -1, 1, 0, -1, -1, 0, 1, -1, 1, 0, 1, -1, 0], float)
_SKEW_SRC = np.array([0, 2, 1, 2, 0, 0, 1, 0, 0])
_SKEW_SIGN = np.array([0, -1, 1, 1, 0, -1, -1, 1, 0], float)


def _batched_skew_pair(vel: np.ndarray) -> np.ndarray:
    """(n, 6) spatial velocities [v, w] -> (n, 3, 6) matrices [ [w]x, -[v]x ]."""
    vw = np.concatenate([vel[:, 3:], vel[:, :3]], axis=1)
    return (vw[:, _PAIR_SRC] * _PAIR_SIGN).reshape(-1, 3, 6)


def _batched_skew(w: np.ndarray) -> np.ndarray:
    """(n, 3) vectors -> (n, 3, 3) cross-product matrices."""
    return (w[:, _SKEW_SRC] * _SKEW_SIGN).reshape(-1, 3, 3)


_BLOCK_INDEX: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}


def _delta_block_index(nf: int, offset: int) -> tuple[np.ndarray, np.ndarray]:
    key = (nf, offset)
    if key not in _BLOCK_INDEX:
        k, i, j = np.meshgrid(np.arange(nf), np.arange(3), np.arange(3), indexing="ij")
        _BLOCK_INDEX[key] = ((3 * k + i).ravel(), (offset + 3 * k + j).ravel())
    return _BLOCK_INDEX[key]


class SensorModel:
    """Specific force of the three modules and its Jacobian w.r.t. (q, v, a).

    Args:
        arm: the arm model (its own Pinocchio data is used).
        frames: sensor frame names.
    """

    def __init__(self, arm: ArmModel, frames: tuple[str, ...] = SENSOR_FRAMES) -> None:
        self.arm = arm
        self.model = arm.model
        self.data = arm.model.createData()
        self.frames = frames
        self.frame_ids = [arm.frame_id(f) for f in frames]
        self.nq = arm.nq

    def specific_force(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, a_root: np.ndarray | None = None
    ) -> np.ndarray:
        """f per frame, (len(frames), 3) [m/s²] (no Jacobian; one kinematics pass).

        ``a_root`` is the root's linear acceleration in the world frame [m/s²] (0 if None).
        """
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, a)
        g_eff = GRAVITY_WORLD if a_root is None else GRAVITY_WORLD - a_root
        out = np.empty((len(self.frames), 3))
        for k, fid in enumerate(self.frame_ids):
            M = pin.updateFramePlacement(model, data, fid)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, _LOCAL)
            out[k] = acc.linear - M.rotation.T @ g_eff
        return out

    def specific_force_jacobian(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """f and df/dx.

        Returns:
            f of shape (3 * len(frames),) [m/s²] and H of shape (3 * len(frames), 3 nq),
            columns ordered [q, v, a].
        """
        model, data, nq = self.model, self.data, self.nq
        pin.computeForwardKinematicsDerivatives(model, data, q, v, a)
        nf = len(self.frames)
        f = np.empty(3 * nf)
        H = np.empty((3 * nf, 3 * nq))
        for k, fid in enumerate(self.frame_ids):
            v_dq, a_dq, a_dv, a_da = pin.getFrameAccelerationDerivatives(model, data, fid, _LOCAL)
            M = pin.updateFramePlacement(model, data, fid)
            vel = pin.getFrameVelocity(model, data, fid, _LOCAL)
            acc = pin.getFrameAcceleration(model, data, fid, _LOCAL)
            w, vl = vel.angular, vel.linear
            g_s = M.rotation.T @ GRAVITY_WORLD
            A = _skew_pair(w, vl)
            r = slice(3 * k, 3 * k + 3)
            f[r] = acc.linear + A[:, :3] @ vl - g_s
            H[r, :nq] = a_dq[:3] + A @ v_dq - hat(g_s) @ a_da[3:]
            H[r, nq : 2 * nq] = a_dv[:3] + A @ a_da
            H[r, 2 * nq :] = a_da[:3]
        return f, H

    def measure_into(
        self,
        q: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        delta: np.ndarray,
        a_root: np.ndarray,
        h_out: np.ndarray,
        H_out: np.ndarray,
    ) -> None:
        """Module readings with soft-tissue rotations, and their Jacobian, in place.

        Module k reads ``h_k = f_k - δ_k × f_k`` (``exp(-[δ_k]) f_k`` to first order).
        The same algebra as :meth:`specific_force_jacobian`, in a compiled kernel.

        Args:
            q: joint angles [rad] (nq,).
            v: joint rates [rad/s] (nq,).
            a: joint accelerations [rad/s²] (nq,).
            delta: module rotations δ [rad], (3 * len(frames),).
            a_root: the root's linear acceleration, world frame [m/s²] (3,).
            h_out: receives the readings [m/s²], (3 * len(frames),).
            H_out: receives dh/d[q, v, a, δ, a_root], (3 * len(frames), 3 nq + 3 *
                len(frames) + 3).
        """
        D4, R, acc = self._frame_derivatives(q, v, a)
        accel_measurement_kernel(D4, R, acc, v, delta, GRAVITY_WORLD - a_root, h_out, H_out)

    def _frame_derivatives(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One kinematics-derivatives pass: per frame (v_dq, a_dq, a_dv, a_da) as
        (nf, 4, 6, nq), R_world_sensor (nf, 3, 3), and the LOCAL spatial acceleration's
        linear part (nf, 3)."""
        model, data = self.model, self.data
        pin.computeForwardKinematicsDerivatives(model, data, q, v, a)
        nf = len(self.frame_ids)
        D4, R, acc = np.empty((nf, 4, 6, self.nq)), np.empty((nf, 3, 3)), np.empty((nf, 3))
        for k, f in enumerate(self.frame_ids):
            D4[k] = pin.getFrameAccelerationDerivatives(model, data, f, _LOCAL)
            R[k] = pin.updateFramePlacement(model, data, f).rotation
            acc[k] = pin.getFrameAcceleration(model, data, f, _LOCAL).linear
        return D4, R, acc

    def measure_into_numpy(
        self,
        q: np.ndarray,
        v: np.ndarray,
        a: np.ndarray,
        delta: np.ndarray,
        a_root: np.ndarray,
        h_out: np.ndarray,
        H_out: np.ndarray,
    ) -> None:
        """:meth:`measure_into` in plain NumPy (the reference for the compiled kernel)."""
        nq = self.nq
        nf = len(self.frame_ids)
        D4, R, acc = self._frame_derivatives(q, v, a)
        J = D4[:, 3]
        vel = J @ v
        vl = vel[:, :3]
        A = _batched_skew_pair(vel)
        Rt = np.transpose(R, (0, 2, 1))
        g_s = Rt @ (GRAVITY_WORLD - a_root)
        f = acc + (A[:, :, :3] @ vl[:, :, None])[:, :, 0] - g_s
        Hk = np.empty((nf, 3, 3 * nq))
        Hk[:, :, :nq] = D4[:, 1, :3] + A @ D4[:, 0] - _batched_skew(g_s) @ J[:, 3:]
        Hk[:, :, nq : 2 * nq] = D4[:, 2, :3] + A @ J
        Hk[:, :, 2 * nq :] = J[:, :3]
        Dm = _batched_skew(delta.reshape(nf, 3))
        h_out[:] = (f - (Dm @ f[:, :, None])[:, :, 0]).ravel()
        H_out[:, : 3 * nq] = (Hk - Dm @ Hk).reshape(3 * nf, 3 * nq)
        rows, cols = _delta_block_index(nf, 3 * nq)
        H_out[rows, cols] = _batched_skew(f).ravel()
        H_out[:, 3 * nq + 3 * nf : 3 * nq + 3 * nf + 3] = (Rt - Dm @ Rt).reshape(3 * nf, 3)

    def specific_force_jacobian_fd(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, eps: float = 1e-6
    ) -> tuple[np.ndarray, np.ndarray]:
        """f and df/dx by central finite differences (2 x 3nq kinematics passes)."""
        x = np.concatenate([q, v, a])
        nq = self.nq

        def h(xx: np.ndarray) -> np.ndarray:
            return self.specific_force(xx[:nq], xx[nq : 2 * nq], xx[2 * nq :]).ravel()

        f0 = h(x)
        H = np.empty((f0.size, x.size))
        for i in range(x.size):
            dx = np.zeros_like(x)
            dx[i] = eps
            H[:, i] = (h(x + dx) - h(x - dx)) / (2 * eps)
        return f0, H
