"""One writer per folder: a lock file that names its holder and dies with it."""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
from collections.abc import Iterator
from pathlib import Path

from mmocap import atomic
from mmocap.errors import MmocapError

LOCK_FILE = ".lock"


def _holder(path: Path) -> str:
    """Who holds a lock file: ``process PID`` (``on HOST`` if not this one), from what it wrote."""
    try:
        fields = path.read_text(encoding="utf-8").split()
    except OSError:
        fields = []
    if not fields:
        return "another process"
    elsewhere = len(fields) > 1 and fields[1] != socket.gethostname()
    return f"process {fields[0]}" + (f" on {fields[1]}" if elsewhere else "")


@contextlib.contextmanager
def folder_lock(folder: Path, key: str) -> Iterator[None]:
    """Hold ``folder/.lock`` (creating the folder) while the block runs: one writer per folder.

    The lock file names the holder's process id and host. The lock itself is an exclusive
    ``flock`` on that file, which the kernel drops when its process dies, however it dies: the
    file of a killed process is then a stale lock, taken over by the next writer.

    Parameters
    ----------
    folder : Path
    key : str
        The option or config key that gave the folder, named when it cannot be written.

    Raises
    ------
    MmocapError
        Naming the folder: another live process holds it, or it cannot be written.
    """
    path = folder / LOCK_FILE
    atomic.make_folder(folder, source=f"{key} ({folder})")  # a part that is a file, a loop, a device: said so
    try:
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise MmocapError(
                    f"is being written by {_holder(path)} (one track or sweep per folder); wait for it to end or stop it",
                    source=folder,
                ) from None
            # The holder may have released and removed the file between our open and flock.
            try:
                if os.path.samestat(os.fstat(fd), os.stat(path)):
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
    except OSError as error:
        raise MmocapError(f"cannot write the folder: {error.strerror}", source=f"{key} ({folder})") from None
    try:
        yield
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)


def check_not_written(folder: str | Path, what: str) -> None:
    """MmocapError naming ``folder`` when a live process holds its lock (a run still being tracked):
    ``what`` (an export, a render) would read it half-written. A stale lock of a killed process is
    no obstacle."""
    path = Path(folder) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return  # no lock file: nobody writes it
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise MmocapError(f"is being written by {_holder(path)}; {what} it when that has finished", source=folder) from None
    finally:
        os.close(fd)
