"""Datagram authentication for DDF links: HMAC-SHA256 with a shared key (Python's :mod:`hmac`).

With a key, every datagram a transport sends (:class:`~fusion.ddf.network.Network`,
:class:`~fusion.ddf.udp.UdpEndpoint`) is followed by a 32-byte tag
``HMAC-SHA256(key, datagram)``; a receiver checks the tag (in constant time) before it reads a
single field of the datagram, and refuses and counts any datagram without the right tag. The
CRC32 of :mod:`fusion.ddf.wire` only catches accidents: anyone on a radio network can send a
message with a valid CRC. The tag is what makes a message trustworthy.

A replayed genuine datagram passes the tag check; the channel filter then treats it as the
duplicate it is (its version is not newer than what the receiver holds, see
:mod:`fusion.ddf.channel`).

Key files (:func:`load_key`): a regular file of at most :data:`MAX_KEY_FILE_BYTES` holding the
key as hexadecimal text (whitespace ignored), at least :data:`MIN_KEY_BYTES` bytes (64 hex
digits). Make one with ``python -c "import secrets; print(secrets.token_hex(32))" > ddf.key``
and ``chmod 600 ddf.key``; every node of the network uses the same file.
"""

from __future__ import annotations

import hashlib
import hmac
import os
from pathlib import Path

from fusion.ddf.errors import AuthenticationError, KeyFileError
from fusion.files import read_regular_file

TAG_SIZE = 32
"""Bytes of the HMAC-SHA256 tag appended to every authenticated datagram."""
MIN_KEY_BYTES = 32
MAX_KEY_FILE_BYTES = 4096


def check_key(key: bytes | bytearray, name: str = "key") -> bytes:
    """A key as bytes, at least :data:`MIN_KEY_BYTES` long.

    Raises
    ------
    KeyFileError
        Not bytes, or too short.
    """
    if not isinstance(key, bytes | bytearray):
        raise KeyFileError(
            f"{name} must be bytes (see fusion.ddf.load_key); got {type(key).__name__}"
        )
    if len(key) < MIN_KEY_BYTES:
        raise KeyFileError(
            f"{name} is {len(key)} bytes; at least {MIN_KEY_BYTES} bytes (256 bits) are needed"
        )
    return bytes(key)


def load_key(path: str | os.PathLike) -> bytes:
    """Read a DDF link key file (hexadecimal text, see the module notes).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    bytes
        The key, at least :data:`MIN_KEY_BYTES` bytes.

    Raises
    ------
    KeyFileError
        Missing, not a regular file, too large, not hexadecimal, or too short (the message names
        the file).
    """
    p = Path(path)
    raw = read_regular_file(p, MAX_KEY_FILE_BYTES, lambda why: KeyFileError(f"{p}: {why}"),
                            what="DDF key file")
    try:
        text = raw.decode("ascii")
        key = bytes.fromhex("".join(text.split()))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise KeyFileError(
            f"{p}: DDF key file must hold the key as hexadecimal text (e.g. the output of "
            f"secrets.token_hex(32)): {exc}"
        ) from None
    return check_key(key, f"{p}: the key")


class Authenticator:
    """Seals and opens datagrams with HMAC-SHA256 under one shared key.

    Parameters
    ----------
    key : bytes
        At least :data:`MIN_KEY_BYTES` bytes (:func:`load_key`).
    """

    __slots__ = ("_key",)

    def __init__(self, key: bytes) -> None:
        self._key = check_key(key)

    def tag(self, datagram: bytes | bytearray | memoryview) -> bytes:
        """The 32-byte tag of ``datagram``."""
        return hmac.new(self._key, datagram, hashlib.sha256).digest()

    def seal(self, datagram: bytes) -> bytes:
        """``datagram`` followed by its tag."""
        return bytes(datagram) + self.tag(datagram)

    def open(self, sealed: bytes | bytearray | memoryview) -> memoryview:
        """The datagram inside ``sealed`` if its tag is right.

        Raises
        ------
        AuthenticationError
            Too short for a tag, or a tag that does not match (wrong key, forged, corrupted).
        """
        mv = memoryview(sealed).cast("B")
        if len(mv) < TAG_SIZE:
            raise AuthenticationError(
                f"datagram of {len(mv)} bytes is shorter than its {TAG_SIZE}-byte HMAC tag"
            )
        body, tag = mv[: len(mv) - TAG_SIZE], mv[len(mv) - TAG_SIZE :]
        if not hmac.compare_digest(self.tag(body), tag):
            raise AuthenticationError(
                "datagram HMAC-SHA256 tag does not match (wrong key or forged)"
            )
        return body

    def __repr__(self) -> str:
        return "Authenticator(HMAC-SHA256, key hidden)"
