"""Sensor channels: the measurements the estimator stacks, each with its rows and its gate.

A channel is one sensor of one node as the estimator sees it: an OLE (one row, the joint
angle [rad]) or an accelerometer (three rows, the specific force in its module frame
[m/s²]). The filter's measurement vector, its noise, its innovation gates, the per-step
masks and the per-sensor counts and flags are all built from a :class:`ChannelLayout` (the
ordered list of channels) instead of fixed offsets; the default list comes from the modules
of the arm spec (:data:`olearm.arm.spec.MODULES`). Each channel kind's measurement function
h(x) with its Jacobian is :mod:`olearm.sensors.measurement`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from olearm.arm.spec import MODULES, SEGMENT_OF_SENSOR
from olearm.errors import OlearmError, UnknownNameError

__all__ = ["CHANNELS", "CHANNEL_KINDS", "DEFAULT_LAYOUT", "Channel", "ChannelLayout"]

CHANNEL_KINDS: dict[str, tuple[int, str]] = {"ole": (1, "rad"), "accel": (3, "m/s²")}
"""Channel kind -> (rows, unit of each row)."""


@dataclass(frozen=True)
class Channel:
    """One sensor of one node.

    Attributes:
        name: e.g. ``ole_elbow`` or ``accel_forearm`` (the name in counts and flags).
        kind: a key of :data:`CHANNEL_KINDS`.
        node: the node that carries it.
        target: what it measures: the joint (OLE) or the sensor frame (accelerometer).
    """

    name: str
    kind: str
    node: int
    target: str

    def __post_init__(self) -> None:
        if self.kind not in CHANNEL_KINDS:
            raise UnknownNameError("channel kind", self.kind, list(CHANNEL_KINDS))

    @property
    def size(self) -> int:
        """Rows in the stacked measurement (also the degrees of freedom of its gate)."""
        return CHANNEL_KINDS[self.kind][0]

    @property
    def unit(self) -> str:
        """Unit of each row."""
        return CHANNEL_KINDS[self.kind][1]


def _default_channels() -> tuple[Channel, ...]:
    ole = tuple(Channel(f"ole_{m.location}", "ole", m.node, m.ole_joint) for m in MODULES)
    acc = tuple(
        Channel(f"accel_{SEGMENT_OF_SENSOR[m.frame]}", "accel", m.node, m.frame) for m in MODULES
    )
    return ole + acc


CHANNELS: tuple[Channel, ...] = _default_channels()
"""The tracker's channels, in row order: the three OLEs, then the three accelerometers."""


class ChannelLayout:
    """Where each channel's rows sit in the stacked measurement.

    Channels of one kind must be contiguous (each kind's measurement function fills its
    rows in one pass).

    Args:
        channels: the channels, in row order.

    Raises:
        OlearmError: no channels, a name twice, or a kind split in two runs.
    """

    def __init__(self, channels: Sequence[Channel] = CHANNELS) -> None:
        self.channels: tuple[Channel, ...] = tuple(channels)
        if not self.channels:
            raise OlearmError("a channel layout needs at least one channel")
        self.names: tuple[str, ...] = tuple(c.name for c in self.channels)
        if len(set(self.names)) != len(self.names):
            raise OlearmError(f"channel names must be unique, got {list(self.names)}")
        sizes = [c.size for c in self.channels]
        self.sizes = np.array(sizes, np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self.n_rows = int(sum(sizes))
        self.kinds: tuple[str, ...] = tuple(dict.fromkeys(c.kind for c in self.channels))
        runs = [
            k
            for i, k in enumerate(c.kind for c in self.channels)
            if i == 0 or k != self.channels[i - 1].kind
        ]
        if len(runs) != len(self.kinds):
            raise OlearmError(f"channels of one kind must be contiguous, got kinds {runs}")
        self.row_channel = np.repeat(np.arange(len(self.channels)), sizes)
        """The channel of each row (n_rows,)."""

    def __len__(self) -> int:
        return len(self.channels)

    def index(self, name: str) -> int:
        """Position of a channel by name.

        Raises:
            UnknownNameError: no such channel.
        """
        try:
            return self.names.index(name)
        except ValueError:
            raise UnknownNameError("channel", name, list(self.names)) from None

    def rows(self, i: int) -> slice:
        """The rows of channel ``i``."""
        return slice(int(self.offsets[i]), int(self.offsets[i] + self.sizes[i]))

    def of_kind(self, kind: str) -> tuple[Channel, ...]:
        """The channels of one kind, in row order."""
        return tuple(c for c in self.channels if c.kind == kind)

    def kind_indices(self, kind: str) -> np.ndarray:
        """Positions of the channels of one kind."""
        return np.array([i for i, c in enumerate(self.channels) if c.kind == kind], np.int64)

    def kind_rows(self, kind: str) -> slice:
        """The (contiguous) rows of one kind's channels (an empty slice if none)."""
        idx = self.kind_indices(kind)
        if not idx.size:
            return slice(0, 0)
        return slice(int(self.offsets[idx[0]]), int(self.offsets[idx[-1]] + self.sizes[idx[-1]]))

    def expand(self, mask: np.ndarray) -> np.ndarray:
        """A per-channel mask (..., n_channels) as a per-row mask (..., n_rows)."""
        return np.asarray(mask, bool)[..., self.row_channel]


DEFAULT_LAYOUT = ChannelLayout(CHANNELS)
"""The layout of :data:`CHANNELS`."""
