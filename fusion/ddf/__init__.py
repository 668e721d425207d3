"""Decentralised data fusion of angular profiles: channel filters on trees (Grime & Durrant-Whyte).

- :class:`FusionNode` (:mod:`fusion.ddf.node`): local profiles per object, channel filters.
- :mod:`fusion.ddf.wire`: the versioned binary message format.
- :class:`Topology` (:mod:`fusion.ddf.topology`): tree check; covariance-intersection links.
- :class:`Network` (:mod:`fusion.ddf.network`): in-process network model on a simulated clock.
- :class:`UdpEndpoint` (:mod:`fusion.ddf.udp`): the same messages over UDP.
"""

from fusion.ddf.ci import CIResult, ci_fuse, sparse_logdet
from fusion.ddf.errors import (
    DDFError,
    MeshMismatchError,
    TopologyError,
    TransportError,
    UnknownObjectError,
    UnknownSenderError,
    WireFormatError,
)
from fusion.ddf.network import LinkModel, Network, NetworkStats
from fusion.ddf.node import FusionNode
from fusion.ddf.topology import Link, Topology
from fusion.ddf.wire import Message, decode, encode, message_size

__all__ = [
    "CIResult",
    "DDFError",
    "FusionNode",
    "Link",
    "LinkModel",
    "MeshMismatchError",
    "Message",
    "Network",
    "NetworkStats",
    "Topology",
    "TopologyError",
    "TransportError",
    "UnknownObjectError",
    "UnknownSenderError",
    "WireFormatError",
    "ci_fuse",
    "decode",
    "encode",
    "message_size",
    "sparse_logdet",
]
