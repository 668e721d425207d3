"""Reading a file a user names: a regular file only, never blocking, with a size limit.

The one place for it: ``fusion`` reads profile and DDF key files with it, and ``sim`` (which may
import ``fusion``) reads scenario and camera-calibration files with it. ``vehicles`` and
``sensors`` may not import ``fusion`` (nor each other), so a reader there (the calibration
YAML of :func:`sensors.camera.load_calibration`) keeps its own check; ``sim`` checks the
calibration file with this module before handing it over.

Each function takes ``refuse(reason) -> Exception``, which makes the exception raised (the
caller's error class, with the file's name); ``what`` names the file in the reason.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a device"),
          (stat.S_ISBLK, "a device"), (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a link"))


def _not_regular(st: os.stat_result, what: str) -> str | None:
    """The reason a file of this status is refused, or None for a regular file."""
    if stat.S_ISREG(st.st_mode):
        return None
    kind = next((name for test, name in _KINDS if test(st.st_mode)), "something else")
    return f"cannot read {what}: {kind}, not a regular file"


def stat_regular_file(path: str | os.PathLike, refuse: Callable[[str], Exception],
                      what: str = "the file") -> os.stat_result:
    """The status of ``path`` if it is a regular file (for readers that open by name, such as
    h5py), without opening it (a FIFO is never waited on).

    Raises
    ------
    Exception
        ``refuse(reason)``: missing, unreadable, or not a regular file.
    """
    try:
        st = os.stat(path)
    except OSError as exc:
        raise refuse(f"cannot read {what} ({exc.strerror or exc})") from None
    reason = _not_regular(st, what)
    if reason is not None:
        raise refuse(reason)
    return st


def read_regular_file(path: str | os.PathLike, limit: int, refuse: Callable[[str], Exception],
                      what: str = "the file") -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes.

    The file is opened without blocking (a FIFO or a device given as the file is refused, never
    waited on) and checked on the open descriptor (no window between the check and the read).

    Raises
    ------
    Exception
        ``refuse(reason)``: missing, unreadable, not a regular file, or larger than ``limit``.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise refuse(f"cannot read {what} ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        reason = _not_regular(st, what)
        if reason is not None:
            raise refuse(reason)
        if st.st_size > limit:
            raise refuse(f"{what} is {st.st_size} bytes; expected at most {limit} bytes")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise refuse(f"cannot read {what} ({exc.strerror or exc})") from None
    finally:
        os.close(fd)
    if len(raw) > limit:
        raise refuse(f"{what} is larger than {limit} bytes")
    return raw
