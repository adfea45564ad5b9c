"""Every file mmocap writes goes through here: whole or not at all, and failures as one line.

A file is written to a hidden temporary sibling, ``.<stem>.<pid>.<random>.tmp<suffix>`` (the suffix
kept, so writers that choose a format by it work), and renamed over its target only once complete.
An ``OSError`` on the way (a full disk, a read-only folder, an I/O error, a parent path that is a
regular file) becomes a :class:`mmocap.errors.MmocapError` naming the file and the reason, and the
temporary is removed.

A process killed mid-write cannot remove its temporary. The first write into a folder therefore
removes the temporaries there whose process is gone (:func:`remove_stale`); readers never see
them, since the names are hidden and end in ``.tmp<suffix>``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import stat
import tempfile
import unicodedata
from collections.abc import Iterable, Iterator
from pathlib import Path

from mmocap.errors import MmocapError

#: ``.<stem>.<pid>.<random>.tmp<suffix>``; names without the pid come from older versions.
_TEMPORARY = re.compile(r"^\..*?(?:\.(?P<pid>\d+))?\.[A-Za-z0-9_]{8}\.tmp(?:\.[^.]*)?$")
# Folders whose stale temporaries this process has already removed.
_swept: set[Path] = set()


def describe(error: OSError) -> str:
    """The reason of an ``OSError`` in words (``No space left on device``)."""
    if error.strerror:
        return error.strerror
    return os.strerror(error.errno) if error.errno else str(error) or error.__class__.__name__


class OSFailure(MmocapError):
    """An ``OSError`` told as one line, ``cannot <doing>: <reason>``; ``errno`` and ``reason`` stay
    at hand for callers that handle some failures themselves (the mask cache goes on without a
    cache on a full disk)."""

    def __init__(self, doing: str, error: OSError, source: str | Path):
        self.errno, self.reason = error.errno, describe(error)
        super().__init__(f"cannot {doing}: {self.reason}", source=source)


@contextlib.contextmanager
def os_errors(path: str | Path, doing: str = "write") -> Iterator[None]:
    """Turn an ``OSError`` raised inside the block into :class:`OSFailure` naming ``path``."""
    try:
        yield
    except OSError as error:
        raise OSFailure(doing, error, path) from None


def output_path(text: str, source: str) -> Path:
    """The path an output option names (``--out``), as given on the command line.

    Raises
    ------
    MmocapError
        Naming ``source``: the text is empty (which would mean the current folder) or holds a
        control character (a newline would split the lines of the files that name the output).
    """
    if not text.strip():
        raise MmocapError("is empty; give a file or folder ('.' is the current folder)", source=source)
    _check_characters(Path(text), source)
    return Path(text)


def _check_characters(path: Path, source: str | Path) -> None:
    char = next((c for c in str(path) if unicodedata.category(c) == "Cc"), None)
    if char is not None:
        # the source shown escaped, so that the one line stays one line
        raise MmocapError(f"the path holds a control character ({char!r}); give a name without one",
                          source=repr(str(source))[1:-1])


def _unusable_link(path: Path) -> str | None:
    """What is wrong with ``path`` if it is a symbolic link that leads nowhere (a loop, a missing target)."""
    if not path.is_symlink():
        return None
    try:
        path.stat()
    except FileNotFoundError:
        return f"{path} is a symbolic link to {os.readlink(path)}, which does not exist"
    except OSError as error:
        if error.errno == errno.ELOOP:
            return f"{path} is a symbolic link that leads back to itself (a loop)"
        return f"{path} is a symbolic link that cannot be followed: {describe(error)}"
    return None


def _kind(path: Path) -> str:
    """What an existing ``path`` is: a folder, a file, a device, a pipe or a socket."""
    mode = path.stat().st_mode
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "a pipe" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a file"


def _not_a_folder(path: Path) -> str:
    """``path`` (which exists and is not a folder) said for what it is."""
    return f"{path} is {_kind(path)}, not a folder"


def _read_only(path: Path) -> bool:
    """Whether an existing file is marked read-only: not writable by this user, or by anyone (root may write it anyway)."""
    return not os.access(path, os.W_OK) or not path.stat().st_mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def check_folder(folder: str | Path, source: str | Path | None = None) -> Path:
    """``folder`` as a Path if it is a folder or can be made one; MmocapError naming ``source``
    (default the folder) if a part of the path is a regular file or a device, a symbolic link
    that leads nowhere (a loop, a missing target), or the path holds a control character."""
    folder = Path(folder)
    source = folder if source is None else source
    _check_characters(folder, source)
    if folder.is_dir():
        return folder
    for part in (folder, *folder.parents):
        problem = _unusable_link(part) or (_not_a_folder(part) if part.exists() and not part.is_dir() else None)
        if problem is not None:
            raise MmocapError(problem.removeprefix(f"{source} ") if part == folder else problem, source=source)
    return folder


def make_folder(folder: str | Path, source: str | Path | None = None) -> Path:
    """Create ``folder`` and its parents if needed.

    Raises
    ------
    MmocapError
        Naming ``source`` (default the folder): what :func:`check_folder` refuses, or the folder
        cannot be made (read-only parent, full disk).
    """
    folder = check_folder(folder, source)
    if folder.is_dir():
        return folder
    with os_errors(folder if source is None else source, f"make the folder {folder}"):
        folder.mkdir(parents=True, exist_ok=True)
    return folder


def check_target(path: str | Path, source: str | Path | None = None) -> Path:
    """``path`` as a Path if a file can be written there; MmocapError naming ``source`` (default the path) if not.

    Checks what can be told before writing, so that a command can refuse before its work: the
    path is a folder or a device, a read-only file, a symbolic link that leads nowhere, holds a
    control character, or a part of its folder is a regular file.
    """
    path = Path(path)
    source = path if source is None else source
    _check_characters(path, source)
    # the path said in the message when the source is an option (``--out: /dev/null is ...``)
    named = "" if str(path) in str(source) else f"{path} "
    problem = _unusable_link(path)
    if problem is not None:
        raise MmocapError(problem.removeprefix(f"{path} ") if not named else problem, source=source)
    if path.is_dir():
        raise MmocapError(f"{named}is a folder, not a file", source=source)
    if path.exists() and not path.is_file():
        raise MmocapError(f"{named}is not a regular file ({_kind(path)}); give a file path", source=source)
    if path.is_file() and _read_only(path):
        raise MmocapError(f"{named}is read-only, so it is not replaced; make it writable or write elsewhere", source=source)
    for part in path.parents:
        problem = _unusable_link(part) or (_not_a_folder(part) if part.exists() and not part.is_dir() else None)
        if problem is not None:
            raise MmocapError(problem, source=source)
    return path


def check_not_input(path: str | Path, inputs: Iterable[str | Path], source: str | Path | None = None) -> Path:
    """``path`` if writing it replaces none of ``inputs``, the files and folders the command reads.

    Raises
    ------
    MmocapError
        Naming ``source`` (default the path): the path is one of the input files (followed through
        symbolic and hard links), or lies inside an input folder.
    """
    path = Path(path)
    source = path if source is None else source
    target = Path(os.path.realpath(path))
    for item in inputs:
        item = Path(item)
        real = Path(os.path.realpath(item))
        same = target == real or (path.exists() and item.exists() and os.path.samefile(path, item))
        if same or (item.is_dir() and target.is_relative_to(real)):
            where = "is" if same and not item.is_dir() else "lies in"
            raise MmocapError(f"{where} {item}, which this command reads; write the output elsewhere", source=source)
    return path


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except OSError:
        return False
    return True


def is_temporary(name: str) -> bool:
    """True for the name of a temporary file of :func:`atomic_path` (a live or a dead one)."""
    return _TEMPORARY.match(name) is not None


def remove_stale(folder: str | Path) -> list[Path]:
    """Remove the temporaries in ``folder`` left by processes that no longer run; the paths removed.

    Temporaries of running processes (another mmocap writing there now) are kept. Errors are
    ignored: a temporary that cannot be removed is only clutter, never read.
    """
    folder = Path(folder)
    removed = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        match = _TEMPORARY.match(entry.name)
        if match is None or (match["pid"] and _pid_alive(int(match["pid"]))):
            continue
        with contextlib.suppress(OSError):
            if entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def temporary_folder(parent: str | Path, prefix: str) -> Iterator[Path]:
    """A hidden folder ``parent/.<prefix>.<pid>.<random>`` for a multi-file output, removed on exit.

    Those of dead processes (a killed run) are removed first (:func:`remove_stale_folders`).
    """
    parent = make_folder(parent)
    remove_stale_folders(parent, prefix)
    with os_errors(parent, "make a temporary folder in"):
        folder = Path(tempfile.mkdtemp(prefix=f".{prefix}.{os.getpid()}.", dir=parent))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def remove_stale_folders(parent: str | Path, prefix: str) -> list[Path]:
    """Remove the :func:`temporary_folder` folders of ``prefix`` in ``parent`` whose process is gone."""
    pattern = re.compile(rf"^\.{re.escape(prefix)}\.(?:(?P<pid>\d+)\.)?[A-Za-z0-9_]{{8}}$")
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(parent):
            match = pattern.match(entry.name)
            if match and entry.is_dir(follow_symlinks=False) and not (match["pid"] and _pid_alive(int(match["pid"]))):
                shutil.rmtree(entry.path, ignore_errors=True)
                removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``, on error it is removed.

    Use it for writers that want a file name (``np.savez``, ``cv2.VideoWriter``, matplotlib). The
    parent folders are made if needed. A writer that reports failure by a return value rather than an
    exception (OpenCV's) must be checked by the caller inside the block.

    Raises
    ------
    MmocapError
        Naming ``path``: an ``OSError`` in the block or while renaming (full disk, read-only folder,
        I/O error), a parent that is a regular file, a target that is a folder or a device, or a
        block that left no file.
    """
    path = check_target(path)
    folder = make_folder(path.parent, source=path)
    if folder.resolve() not in _swept:
        remove_stale(folder)
        _swept.add(folder.resolve())
    with os_errors(path):
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.{os.getpid()}.", suffix=f".tmp{path.suffix}", dir=folder)
        os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if not tmp.is_file():
            raise MmocapError("the writer made no file", source=path)
        # mkstemp makes the file private (0600); give it the mode a plain open() would have.
        os.chmod(tmp, (stat.S_IRUSR | stat.S_IWUSR | stat.S_IRGRP | stat.S_IWGRP | stat.S_IROTH | stat.S_IWOTH) & ~_umask())
        os.replace(tmp, path)
    except BaseException as error:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise OSFailure("write", error, path) from None
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path` for the errors)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)


def write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, UTF-8 (see :func:`atomic_path` for the errors)."""
    write_bytes(path, text.encode("utf-8"))


class AppendFile:
    """A text file (UTF-8) appended to as work proceeds, such as a run's poses.csv; see :func:`open_append`."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        with os_errors(self.path, "open for appending"):
            self._handle = open(self.path, "a", encoding="utf-8")

    def write(self, text: str) -> None:
        """Append ``text`` and flush it to the OS, so that a kill loses at most a partial last line."""
        with os_errors(self.path):
            self._handle.write(text)
            self._handle.flush()

    def close(self) -> None:
        with os_errors(self.path):
            self._handle.close()

    def __enter__(self) -> AppendFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_append(path: str | Path) -> AppendFile:
    """Open ``path`` to append to (``with open_append(path) as rows: rows.write(line)``).

    Not atomic by nature: a reader must ignore a partial last line. Unlike a plain ``open``, a
    write error (a full disk) becomes MmocapError naming the file, while other errors in the
    ``with`` block are left alone.
    """
    return AppendFile(path)


def write_files(texts: dict[str | Path, str]) -> None:
    """Write several text files (UTF-8) that belong together: all are renamed into place only when all are written."""
    with contextlib.ExitStack() as stack:
        for path, text in texts.items():
            tmp = stack.enter_context(atomic_path(path))
            with open(tmp, "wb") as handle:
                handle.write(text.encode("utf-8"))


def check_video(tmp: Path, path: str | Path, frames: int) -> None:
    """MmocapError naming ``path`` unless the video ``tmp`` reads back with ``frames`` frames.

    ``cv2.VideoWriter`` reports no write error: on a full disk it leaves a short or empty file.
    Reading the frame count back (from the container's header) costs one open.
    """
    import cv2

    capture = cv2.VideoCapture(str(tmp))
    try:
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) if capture.isOpened() else 0
    finally:
        capture.release()
    if count != frames:
        raise MmocapError(f"cannot write the video: {max(count, 0)} of its {frames} frames read back (is the disk full?)",
                          source=path)
