"""Exceptions raised by :mod:`fusion.ddf` (all derive from :class:`fusion.errors.FusionError`)."""

from __future__ import annotations

from fusion.errors import FusionError, FusionValueError


class DDFError(FusionError):
    """Base class of every decentralised-data-fusion error."""


class WireFormatError(DDFError, FusionValueError):
    """Bytes that are not a valid message: truncated, corrupt (CRC), bad magic/version/counts."""


class UnknownSenderError(DDFError, FusionValueError):
    """A message from a node that is not a neighbour of the receiver (or addressed elsewhere)."""


class UnknownObjectError(DDFError, FusionValueError):
    """A message or call for an object id the node does not track."""


class MeshMismatchError(DDFError, FusionValueError):
    """A message built on another mesh, state size or consistency model than the receiver's."""


class TopologyError(DDFError, FusionValueError):
    """A network layout that is not allowed (a cycle of channel links, a self link ...).

    ``cycle`` holds the node ids around a refused cycle (first node repeated at the end), or
    is empty.
    """

    def __init__(self, message: str, cycle: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.cycle = tuple(cycle)

    def __reduce__(self) -> tuple:
        return (type(self), (str(self), self.cycle))


class TransportError(DDFError):
    """A transport (UDP socket) failed or timed out."""
