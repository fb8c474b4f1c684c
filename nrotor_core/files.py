"""Reading a file a user names (a preset, a student's exercise file): regular files only, capped.

A path may name a named pipe (reading it blocks until something writes), a device
(``/dev/zero`` never ends), a socket or a folder. :func:`read_regular_file` opens the path
without blocking, checks what it opened (not the name, which could be swapped in between)
and reads at most ``limit + 1`` bytes, so no path can hang a reader or fill the memory.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

__all__ = ["FileRefused", "read_regular_file"]


class FileRefused(Exception):
    """A file :func:`read_regular_file` did not read; callers turn it into their own error.

    Attributes
    ----------
    reason : str
        ``"unreadable"`` (``detail``: the system's words, e.g. "No such file or directory"),
        ``"not regular"`` (``detail``: "a named pipe", "a device", "a directory", "a socket") or
        ``"too large"`` (``size``: its size in bytes, or None when it only grew past the limit
        while being read).
    """

    def __init__(self, reason: str, detail: str = "", size: int | None = None):
        super().__init__(f"{reason}: {detail or size}")
        self.reason, self.detail, self.size = reason, detail, size


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_regular_file(path, limit: int) -> bytes:
    """The bytes of ``path``, a regular file of at most ``limit`` bytes; :class:`FileRefused` otherwise."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a FIFO must not block the open
    except OSError as err:
        raise FileRefused("unreadable", err.strerror or str(err)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise FileRefused("not regular", _kind(info.st_mode))
        if info.st_size > limit:
            raise FileRefused("too large", size=info.st_size)
        chunks, left = [], limit + 1
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 16))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as err:
        raise FileRefused("unreadable", err.strerror or str(err)) from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:
        raise FileRefused("too large")
    return data
