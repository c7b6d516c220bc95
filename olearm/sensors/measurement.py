"""Each channel kind's measurement function h(x) and its Jacobian H(x), on the arm model.

The estimator's state starts ``[q, v, a]`` (joint angles [rad], rates [rad/s],
accelerations [rad/s²], nq each), then the states the channel kinds add (:attr:`n_aux`).
Each model fills its channels' rows of the stacked h and H in place:

* :class:`OleMeasurement`: an OLE reads its joint's angle, ``h = q_j`` (a constant H), and
  with ``slip`` its skin's slip too, ``h = q_j + s_j``: one state per OLE (s_j [rad]), whose
  process the filter sets (a first-order Gauss-Markov; the simulator's slip is band-limited,
  so a white-noise model would let a smoother average an error that does not average); with
  ``offset`` also a constant offset o_j [rad] (zero and certain until the encoder jumps:
  then it is as uncertain as the jump, which the accelerometers may or may not resolve).
* :class:`AccelMeasurement`: a module reads the specific force in its frame, turned by its
  soft-tissue rotation δ_k: ``h_k = exp(-[δ_k]) f_k ~ f_k - δ_k x f_k`` with
  ``f_k = a_k + ω x v - Rᵀ(g - a_root)`` (:class:`~olearm.sensors.specific_force.SensorModel`).
  It adds 3 states per module (δ_k [rad]) and 3 shared ones (the root's linear acceleration
  a_root [m/s², world]), right after ``[q, v, a]``, in that order (its compiled Jacobian
  kernel writes those columns); the other kinds' states follow.

:func:`measurement_models` builds the models of a :class:`~olearm.sensors.channels.ChannelLayout`
with the noise SDs the estimator chose; a new channel kind is a new class here plus its
entry in :data:`~olearm.sensors.channels.CHANNEL_KINDS`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from olearm.arm.model import ArmModel
from olearm.errors import OlearmError
from olearm.sensors.channels import Channel, ChannelLayout
from olearm.sensors.specific_force import SensorModel

__all__ = ["AccelMeasurement", "ChannelModel", "OleMeasurement", "measurement_models"]


class ChannelModel:
    """What every channel kind's model has.

    Attributes:
        kind: the channel kind.
        channels: its channels, in row order.
        rows: its rows in the stacked measurement.
        noise_var: white-noise variance of each of its rows (in the row's unit²).
        n_aux: states it adds after ``[q, v, a]`` (and after the kinds before it).
        aux: where those states sit in x (set by :func:`measurement_models`).
    """

    kind = ""

    def __init__(self, channels: tuple[Channel, ...], rows: slice, noise_sd: np.ndarray) -> None:
        self.channels = channels
        self.rows = rows
        n = rows.stop - rows.start
        sd = (
            np.broadcast_to(np.asarray(noise_sd, float), (n,))
            if np.size(noise_sd) in (1, n)
            else None
        )
        if sd is None:
            raise OlearmError(
                f"{self.kind} noise SD must be one value or {n}, got {np.size(noise_sd)}"
            )
        self.noise_var = np.array(sd) ** 2
        self.n_aux = 0
        self.aux = slice(0, 0)

    def set_constant_jacobian(self, H_rows: np.ndarray) -> None:
        """Write the parts of its rows of H that never change (once, at construction)."""

    def fill(self, x: np.ndarray, nq: int, h_rows: np.ndarray, H_rows: np.ndarray) -> None:
        """Fill its rows of h and the state-dependent parts of H at state x."""
        raise NotImplementedError

    def predict(self, x: np.ndarray, nq: int) -> np.ndarray:
        """h(x) of its rows alone (no Jacobian)."""
        raise NotImplementedError


class OleMeasurement(ChannelModel):
    """OLE channels: each reads its joint's angle [rad], plus its skin slip with ``slip``."""

    kind = "ole"

    def __init__(
        self,
        arm: ArmModel,
        channels: tuple[Channel, ...],
        rows: slice,
        noise_sd: np.ndarray,
        slip: bool = False,
        offset: bool = False,
    ) -> None:
        super().__init__(channels, rows, noise_sd)
        self.joint_idx = np.array([arm.joint_index(c.target) for c in channels], np.int64)
        self.slip = slip
        self.offset = offset
        self.n_aux = len(channels) * (int(slip) + int(offset))

    @property
    def i_slip(self) -> slice:
        """The slip states s_j in x (empty without slip)."""
        n = len(self.channels) if self.slip else 0
        return slice(self.aux.start, self.aux.start + n)

    @property
    def i_offset(self) -> slice:
        """The offset states o_j in x (empty without offsets)."""
        return slice(self.i_slip.stop, self.aux.stop)

    def set_constant_jacobian(self, H_rows: np.ndarray) -> None:
        rows = np.arange(self.joint_idx.size)
        H_rows[rows, self.joint_idx] = 1.0
        for part in (self.i_slip, self.i_offset):
            if part.stop > part.start:
                H_rows[rows, np.arange(part.start, part.stop)] = 1.0

    def fill(self, x: np.ndarray, nq: int, h_rows: np.ndarray, H_rows: np.ndarray) -> None:
        h_rows[:] = self.predict(x, nq)

    def predict(self, x: np.ndarray, nq: int) -> np.ndarray:
        q = np.array(x[self.joint_idx], float)
        if self.aux.stop > self.aux.start:
            q += x[self.aux].reshape(-1, len(self.channels)).sum(axis=0)
        return q


class AccelMeasurement(ChannelModel):
    """Accelerometer channels: the specific force in each module frame [m/s²], with the
    modules' soft-tissue rotations and the root's acceleration as added states."""

    kind = "accel"

    def __init__(
        self, arm: ArmModel, channels: tuple[Channel, ...], rows: slice, noise_sd: np.ndarray
    ) -> None:
        super().__init__(channels, rows, noise_sd)
        self.sm = SensorModel(arm, tuple(c.target for c in channels))
        self.n_aux = 3 * len(channels) + 3

    @property
    def i_sta(self) -> slice:
        """The soft-tissue rotations δ in x."""
        return slice(self.aux.start, self.aux.start + 3 * len(self.channels))

    @property
    def i_root(self) -> slice:
        """The root's linear acceleration in x."""
        return slice(self.aux.stop - 3, self.aux.stop)

    def fill(self, x: np.ndarray, nq: int, h_rows: np.ndarray, H_rows: np.ndarray) -> None:
        self.sm.measure_into(
            x[:nq],
            x[nq : 2 * nq],
            x[2 * nq : 3 * nq],
            x[self.i_sta],
            x[self.i_root],
            h_rows,
            H_rows,
        )

    def predict(self, x: np.ndarray, nq: int) -> np.ndarray:
        f = self.sm.specific_force(x[:nq], x[nq : 2 * nq], x[2 * nq : 3 * nq], x[self.i_root])
        d = x[self.i_sta].reshape(-1, 3)
        return np.asarray((f - np.cross(d, f)).ravel())


_KINDS: dict[str, type[OleMeasurement] | type[AccelMeasurement]] = {
    "ole": OleMeasurement,
    "accel": AccelMeasurement,
}


def measurement_models(
    arm: ArmModel,
    layout: ChannelLayout,
    noise_sd: Mapping[str, float | np.ndarray | tuple[float, ...]],
    *,
    ole_slip: bool = False,
    ole_offset: bool = False,
) -> list[ChannelModel]:
    """The measurement model of each channel kind of a layout, their added states placed.

    Args:
        arm: the arm model.
        layout: the channels.
        noise_sd: kind -> white-noise SD of its rows (one value, or one per row).
        ole_slip: give each OLE a skin-slip state.
        ole_offset: give each OLE an offset state (after the slip states).

    Returns:
        One model per kind, in row order. Their :attr:`~ChannelModel.aux` slices follow
        ``[q, v, a]``: the accelerometers' first (their kernel writes those columns), then
        the other kinds' in row order.

    Raises:
        OlearmError: a kind without a noise SD.
    """
    models: list[ChannelModel] = []
    for kind in layout.kinds:
        if kind not in noise_sd:
            raise OlearmError(f"no noise SD for the {kind!r} channels")
        sd = np.asarray(noise_sd[kind])
        chans, rows = layout.of_kind(kind), layout.kind_rows(kind)
        if kind == "ole":
            models.append(OleMeasurement(arm, chans, rows, sd, slip=ole_slip, offset=ole_offset))
        else:
            models.append(_KINDS[kind](arm, chans, rows, sd))
    start = 3 * arm.nq
    for model in sorted(models, key=lambda m: not isinstance(m, AccelMeasurement)):
        model.aux = slice(start, start + model.n_aux)
        start += model.n_aux
    return models
