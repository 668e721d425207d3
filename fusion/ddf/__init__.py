"""Decentralised data fusion of angular profiles: channel filters on trees (Grime & Durrant-Whyte).

- :class:`FusionNode` (:mod:`fusion.ddf.node`): local profiles per object, channel filters.
- :mod:`fusion.ddf.wire`: the versioned binary message format.
- :class:`Topology` (:mod:`fusion.ddf.topology`): tree check; covariance-intersection links.
- :class:`Network` (:mod:`fusion.ddf.network`): in-process network model on a simulated clock.
- :class:`UdpEndpoint` (:mod:`fusion.ddf.udp`): the same messages over UDP.
- :func:`load_key` / :class:`Authenticator` (:mod:`fusion.ddf.auth`): HMAC-SHA256 over every
  datagram of a transport given a key.
"""

from fusion.ddf.auth import Authenticator, load_key
from fusion.ddf.ci import CIResult, ci_fuse, sparse_logdet
from fusion.ddf.errors import (
    AuthenticationError,
    CapacityError,
    DDFError,
    KeyFileError,
    MeshMismatchError,
    OutOfWindowError,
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
    "AuthenticationError",
    "Authenticator",
    "CIResult",
    "CapacityError",
    "DDFError",
    "FusionNode",
    "KeyFileError",
    "Link",
    "LinkModel",
    "MeshMismatchError",
    "Message",
    "Network",
    "NetworkStats",
    "OutOfWindowError",
    "Topology",
    "TopologyError",
    "TransportError",
    "UnknownObjectError",
    "UnknownSenderError",
    "WireFormatError",
    "ci_fuse",
    "decode",
    "encode",
    "load_key",
    "message_size",
    "sparse_logdet",
]
