"""Sending telemetry live over a pymavlink connection string, optionally paced at wall-clock
speed.

Loopback (:data:`DEFAULT_CONNECTION`) is the default; any other address is used only when the
user gives it. Only network connections are accepted (``udpout:``, ``udpin:``, ``udp:``,
``udpbcast:``, ``tcp:``, ``tcpin:``), never a file or serial device.
"""

from __future__ import annotations

import ipaddress
import socket
import time
from collections.abc import Callable

from sim.telemetry.errors import TelemetryError

#: Where ``--mavlink`` sends with no address: a ground-control program on this machine
#: (QGroundControl listens on UDP 14550; MAVProxy ``--master udpin:127.0.0.1:14550``).
DEFAULT_CONNECTION = "udpout:127.0.0.1:14550"
#: Largest datagram the sender builds from whole frames (bytes; below a 1500-byte MTU).
DATAGRAM_BYTES = 1400
_KINDS = ("udpout", "udpin", "udp", "udpbcast", "tcp", "tcpin")


def parse_connection(conn: str) -> tuple[str, str, int]:
    """``(kind, host, port)`` of a network connection string; raises TelemetryError."""
    parts = str(conn).split(":")
    if len(parts) != 3 or parts[0] not in _KINDS:
        raise TelemetryError(f"--mavlink {conn!r}: expected a pymavlink network connection "
                             f"KIND:HOST:PORT with KIND one of {', '.join(_KINDS)} (e.g. "
                             f"{DEFAULT_CONNECTION})")
    kind, host, port = parts
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not 0 < p < 65536:
        raise TelemetryError(f"--mavlink {conn!r}: port {port!r}, expected 1 .. 65535")
    if not host:
        raise TelemetryError(f"--mavlink {conn!r}: no host")
    return kind, host, p


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (names are resolved)."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        infos = socket.getaddrinfo(host, None)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


class LiveSender:
    """Sends records (``(unix_us, frame)``) over a pymavlink connection.

    Parameters
    ----------
    connection : str
        pymavlink connection string (network kinds only).
    realtime : bool
        Pace sending so that simulation time follows wall-clock time.
    clock, sleep : callables
        Wall clock and sleep (tests pass fakes).
    """

    def __init__(self, connection: str = DEFAULT_CONNECTION, realtime: bool = False,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        kind, host, _port = parse_connection(connection)
        from pymavlink import mavutil

        self.connection = connection
        self.loopback = is_loopback(host) if kind != "udpbcast" else False
        self.realtime = realtime
        self._clock = clock
        self._sleep = sleep
        self._t0: tuple[float, float] | None = None
        try:
            self._conn = mavutil.mavlink_connection(connection, source_system=255,
                                                    autoreconnect=True)
        except Exception as exc:  # pymavlink raises OSError, socket.error, ...
            raise TelemetryError(f"--mavlink {connection!r}: cannot open ({exc})") from exc
        self.sent = 0
        self.errors = 0

    def send(self, t_sim: float, records: list[tuple[int, bytes]]) -> None:
        """Send records due at simulation time ``t_sim`` (s)."""
        if self.realtime:
            now = self._clock()
            if self._t0 is None:
                self._t0 = (now, t_sim)
            wait = self._t0[0] + (t_sim - self._t0[1]) - now
            if wait > 0:
                self._sleep(wait)
        # the records of one call go out together, several frames per datagram (as MAVLink
        # over UDP allows) up to DATAGRAM_BYTES
        chunk: list[bytes] = []
        size = 0
        for i, (_, buf) in enumerate(records):
            chunk.append(buf)
            size += len(buf)
            last = i == len(records) - 1
            if last or size + len(records[i + 1][1]) > DATAGRAM_BYTES:
                try:
                    self._conn.write(b"".join(chunk))
                    self.sent += len(chunk)
                except OSError:  # nobody listening (ICMP refused) must not stop the run
                    self.errors += len(chunk)
                chunk, size = [], 0

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass
