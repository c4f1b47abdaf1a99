"""Writing output files without losing what is there: checked paths, atomic replacement,
and a lock that keeps two runs off one file.

A file is replaced through a temporary file in the same folder and a rename, so a reader
(or a run killed at any moment) sees the old file or the new one, never a mix. A failed
write raises :class:`OutputError` with one line and leaves the old file as it was.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "PNG",
    "OutputError",
    "atomic_write_bytes",
    "atomic_write_figure",
    "check_kind",
    "check_output_path",
    "output_lock",
]


class OutputError(OSError):
    """An output that cannot be written; the message is one line naming the file and the fix."""


def check_output_path(path: str | os.PathLike[str], option: str) -> Path:
    """The path of an output file, refused (one line) unless a regular file can go there.

    Refused: an empty name, a name ending in a slash, an existing folder, an existing
    non-regular file (a device node such as ``/dev/null`` would be replaced by a regular
    file), a write-protected file (which an atomic rename would replace all the same), a
    missing folder, a folder the process cannot write to.
    """
    text = os.fspath(path)
    if not text:
        raise OutputError(f"{option} '': empty file name; give a path such as results.csv")
    if text.endswith(("/", os.sep)):
        raise OutputError(f"{option} {text}: ends in a slash, a folder's name; give a file name")
    target = Path(text)
    try:
        mode = target.stat().st_mode
    except FileNotFoundError:
        mode = None
    except OSError as error:
        raise OutputError(f"{option} {target}: cannot check it ({error.strerror})") from None
    if mode is not None and stat.S_ISDIR(mode):
        raise OutputError(f"{option} {target}: is a folder; give a file name inside it")
    if mode is not None and not stat.S_ISREG(mode):
        raise OutputError(
            f"{option} {target}: not a regular file (a device, pipe or socket), which would be "
            "replaced; give a file name"
        )
    # no write bit for anyone is write-protected for root too, whom os.access lets write
    if mode is not None and (not mode & 0o222 or not os.access(target, os.W_OK)):
        raise OutputError(
            f"{option} {target}: the file is write-protected; make it writable or give another name"
        )
    folder = target.parent
    if not folder.is_dir():
        raise OutputError(f"{option} {target}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(
            f"{option} {target}: no permission to write in folder {folder}; choose another folder"
        )
    return target


#: The first bytes of a PNG, what every figure of the library is written as.
PNG = b"\x89PNG\r\n\x1a\n"


def check_kind(target: Path, option: str, starts: tuple[bytes, ...], what: str) -> None:
    """Refuse to replace an existing file that holds something other than this output's
    kind (``what``, whose files begin with one of ``starts``): a measurement, a stack file or
    another tool's output would be lost. An empty file, or one of the kind, is replaced."""
    try:
        with open(target, "rb") as f:
            head = f.read(256)
    except OSError:
        return  # nothing there (or unreadable): check_output_path's and the write's to say
    head = head.removeprefix(b"\xef\xbb\xbf").lstrip()
    if head and not head.startswith(starts):
        raise OutputError(
            f"{option} {target}: exists and is not {what}, so writing would lose it; give "
            "another name or remove it first"
        )


def _new_file_mode(target: Path) -> int:
    """An existing file keeps its mode; a new one gets 0o666 less the umask (as open() would)."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        pass
    # umask can only be read by setting it; set back at once (the CLI is single-threaded)
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _cannot(target: Path, error: OSError) -> OutputError:
    why = error.strerror or str(error)
    hint = {
        errno.ENOSPC: "free some space",
        errno.EDQUOT: "free some space",
        errno.EROFS: "the file system is read-only: choose another folder",
        errno.EACCES: "choose a folder you may write to",
        errno.EPERM: "choose a folder you may write to",
    }.get(error.errno or 0, "check the folder")
    state = "it is unchanged" if target.exists() else "it was not written"
    return OutputError(f"{target}: cannot write ({why}); {state}; {hint}")


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Replace ``path`` by ``data``: temporary file in the same folder, fsync, rename.

    Raises
    ------
    OutputError
        Disk full, read-only file system, no permission, ...: the temporary file is removed
        and ``path`` is left as it was.
    """
    target = _through_links(Path(path))
    folder = target.parent if str(target.parent) else Path(".")
    mode = _new_file_mode(target)
    try:
        fd, temporary = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as error:
        raise _cannot(target, error) from None
    try:
        try:
            os.fchmod(fd, mode)  # mkstemp makes 0600
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(temporary, target)
    except OSError as error:
        Path(temporary).unlink(missing_ok=True)
        raise _cannot(target, error) from None
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def atomic_write_figure(fig: Any, path: str | os.PathLike[str], **savefig: Any) -> None:
    """Render a matplotlib figure as PNG in memory, then :func:`atomic_write_bytes` it
    (never over a file that is not a PNG)."""
    check_kind(Path(path), "figure", (PNG,), "a PNG")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", **savefig)
    atomic_write_bytes(path, buffer.getvalue())


def lock_path(target: Path) -> Path:
    """The lock file of an output: a hidden sibling, ``.<name>.lock``, of the file a link
    points to (two runs that reach one file through links lock each other)."""
    real = _through_links(target)
    return real.parent / f".{real.name}.lock"


def _through_links(path: Path) -> Path:
    """The file a symbolic link (or a chain of them) points to; other paths as given. A
    write replaces that file, not the link, so every path to it sees the new rows."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


@contextlib.contextmanager
def output_lock(path: str | os.PathLike[str], *, wait: bool = False) -> Iterator[None]:
    """Hold an exclusive lock on an output file for as long as the block runs.

    The lock is ``flock`` on ``.<name>.lock`` beside the file, so the kernel drops it when
    its holder dies (no stale lock after a kill). Without ``wait`` a held lock raises
    :class:`OutputError` naming the holder's process id; with it, the call blocks.
    """
    target = Path(path)
    lock = lock_path(target)
    fd = _acquire(target, lock, wait)
    try:
        with contextlib.suppress(OSError):  # the holder's id is for messages only
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        # unlinked while held: a waiter that then gets the old inode sees it gone and retries
        lock.unlink(missing_ok=True)
        os.close(fd)


def _acquire(target: Path, lock: Path, wait: bool) -> int:
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, _new_file_mode(lock))
        except OSError as error:
            raise _cannot(lock, error) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise OutputError(
                f"{target}: another fresnel-fit run (process {holder}) is writing it; wait for "
                "it to finish, add --wait, or choose another --out"
            ) from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)  # the holder removed the file as it let go: lock the one there now
