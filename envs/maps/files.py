"""Reading a small regular file without blocking or filling memory (maps, scenarios, stored models), and files
a task carried in place of paths that need not exist on the machine running it."""

from __future__ import annotations

import errno
import os
import stat
from collections.abc import Iterator, Mapping, MutableMapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def overlaid(registry: MutableMapping[str, Any], entries: Mapping[str, Any]) -> Iterator[None]:
    """Within the block, ``registry`` also holds ``entries``; afterwards exactly what it held before (nested
    blocks included)."""
    saved = dict(registry)
    registry.update(entries)
    try:
        yield
    finally:
        registry.clear()
        registry.update(saved)


class FileRefused(ValueError):
    """A path that is not a small regular file; ``str(err)`` is the reason (without the path)."""


def read_regular_file(path: str | Path, limit: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes. A folder, FIFO, device or socket is refused
    without blocking (opened non-blocking, checked with ``fstat``), and at most ``limit + 1`` bytes are read,
    so a file that grows while read is refused too. Raises :class:`FileRefused` (or ``FileNotFoundError``)."""
    a = f"an {what}" if what[:1] in "aeiou" else f"a {what}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise
    except OSError as exc:
        if exc.errno == errno.EISDIR:
            raise FileRefused(f"is a directory, expected {a}") from None
        raise FileRefused(f"cannot read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise FileRefused(f"is a directory, expected {a}")
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(f"not a regular file (a device, FIFO or socket), expected {a}")
        if st.st_size > limit:
            raise FileRefused(f"{st.st_size:,} bytes, larger than any {what} ({limit:,} bytes at most)")
        chunks, n = [], 0
        while n <= limit:
            try:
                b = os.read(fd, min(1 << 16, limit + 1 - n))
            except OSError as exc:
                raise FileRefused(f"cannot read: {exc.strerror or exc}") from None
            if not b:
                break
            chunks.append(b)
            n += len(b)
        if n > limit:
            raise FileRefused(f"more than {limit:,} bytes, larger than any {what}")
        return b"".join(chunks)
    finally:
        os.close(fd)
