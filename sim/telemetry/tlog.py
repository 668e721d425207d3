"""The ground-station ``.tlog`` format: an 8-byte big-endian Unix time in microseconds before
each raw MAVLink frame.

The writer flushes after every batch of records, so an interrupted run leaves a file that
parses up to its last whole message. The reader survives what real logs contain (garbage
between frames, bad CRCs, MAVLink 1 and 2 mixed, unknown messages, a truncated end): it skips
what it cannot use and counts why. Frames are decoded (CRC, unpacking) by pymavlink; this
module only finds where each tlog record starts, from the frame's start marker and length
byte as pymavlink's constants give them.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from sim.telemetry.dialect import mavlink, new_link
from sim.telemetry.errors import TelemetryLogError

_V1 = mavlink.PROTOCOL_MARKER_V1
_V2 = mavlink.PROTOCOL_MARKER_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
#: Frame length beyond the payload: header + 2-byte CRC (MAVLink 2 header is 10 bytes incl.
#: the marker, MAVLink 1's 6).
_EXTRA_V2 = mavlink.HEADER_LEN_V2 + 2
_EXTRA_V1 = mavlink.HEADER_LEN_V1 + 2
_SIG_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
#: Timestamps at or beyond this (us, about year 148,000) are not times: kept as -1.
_MAX_TS = 1 << 62
#: Smallest record (timestamp + empty MAVLink 1 frame).
_MIN_RECORD = 8 + _EXTRA_V1


class TlogWriter:
    """Appends records to a ``.tlog`` file.

    Parameters
    ----------
    path : path-like
        Created (parents too), truncated.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self.records = 0

    def write(self, records: list[tuple[int, bytes]]) -> None:
        """Write ``(unix_time_usec, frame)`` records and flush them to the OS."""
        if not records or self._fh is None:
            return
        self._fh.write(b"".join(int(ts).to_bytes(8, "big") + buf for ts, buf in records))
        self._fh.flush()
        self.records += len(records)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


@dataclass
class TlogContents:
    """What a tlog held.

    Attributes
    ----------
    path : Path
    records : list of (int, MAVLink_message)
        ``(tlog unix time in microseconds, message)`` in file order (-1: a timestamp that is
        not a time); bad-data and unknown messages excluded.
    skipped : Counter
        Why bytes or records were skipped: ``"garbage bytes"`` (bytes, not records),
        ``"bad CRC"``, ``"unknown message id"``, ``"undecodable frame"``, ``"truncated end"``.
    n_bytes : int
    """

    path: Path
    records: list = field(default_factory=list)
    skipped: Counter = field(default_factory=Counter)
    n_bytes: int = 0

    def counts(self) -> Counter:
        """Messages per type."""
        return Counter(m.get_type() for _, m in self.records)


def _frame_len(data: bytes, i: int) -> int:
    """Length of the frame starting at ``data[i]`` (0 if no frame marker there)."""
    b = data[i]
    if b == _V2:
        n = data[i + 1] + _EXTRA_V2
        return n + _SIG_LEN if data[i + 2] & _SIGNED else n
    if b == _V1:
        return data[i + 1] + _EXTRA_V1
    return 0


def _classify(exc: Exception) -> str:
    text = str(exc).lower()
    if "crc" in text:
        return "bad CRC"
    if "unknown" in text:
        return "unknown message id"
    return "undecodable frame"


def read_tlog(path: str | os.PathLike) -> TlogContents:
    """Read a ``.tlog``.

    Raises
    ------
    TelemetryLogError
        The file cannot be read at all (missing, a directory, unreadable).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise TelemetryLogError(f"{p}: cannot read the telemetry log ({exc.strerror or exc})"
                                ) from exc
    out = TlogContents(p, n_bytes=len(data))
    mav = new_link(255, 0)
    decode = mav.decode
    records = out.records
    skipped = out.skipped
    n = len(data)
    pos = 0
    cut = False
    lost_at = -1  # start of the bytes being skipped while resynchronising (-1: in sync)
    while pos + _MIN_RECORD <= n:
        length = _frame_len(data, pos + 8)
        end = pos + 8 + length
        if length and end <= n:
            try:
                msg = decode(bytearray(data[pos + 8:end]))
                reason = "unknown message id" if msg.get_type().startswith("UNKNOWN_") else ""
            except Exception as exc:  # pymavlink raises MAVError, struct.error, ...
                reason = _classify(exc)
            if not reason:
                if lost_at >= 0:
                    skipped["garbage bytes"] += pos - lost_at
                    lost_at = -1
                    cut = False
                ts = int.from_bytes(data[pos:pos + 8], "big")
                if ts >= _MAX_TS:
                    skipped["bad tlog timestamp"] += 1
                    ts = -1
                records.append((ts, msg))
                pos = end
                continue
            if lost_at < 0:
                skipped[reason] += 1
                # an unknown id has no CRC to check: skip it when a whole record follows it
                if reason == "unknown message id" and _decodes(decode, data, end):
                    pos = end
                    continue
                lost_at = pos
                cut = False
        elif lost_at < 0:
            lost_at = pos
            # an in-sync record whose frame runs past the end: the file is cut there, unless
            # a good record follows (then its length byte was corrupt)
            cut = bool(length)
        nxt = _next_marker(data, pos + 9)
        if nxt < 0:
            break
        pos = nxt - 8
    if lost_at >= 0 and cut:
        skipped["truncated end"] += 1
    elif lost_at >= 0:
        skipped["garbage bytes"] += n - lost_at
    elif pos < n:
        skipped["truncated end"] += 1
    return out


def _decodes(decode, data: bytes, i: int) -> bool:
    """Whether a known, CRC-valid record starts at ``data[i]``."""
    if i + _MIN_RECORD > len(data):
        return i == len(data)
    length = _frame_len(data, i + 8)
    if not length or i + 8 + length > len(data):
        return False
    try:
        return not decode(bytearray(data[i + 8:i + 8 + length])).get_type().startswith("UNKNOWN")
    except Exception:
        return False


def _next_marker(data: bytes, start: int) -> int:
    a = data.find(bytes((_V2,)), start)
    b = data.find(bytes((_V1,)), start)
    if a < 0:
        return b
    if b < 0:
        return a
    return min(a, b)
