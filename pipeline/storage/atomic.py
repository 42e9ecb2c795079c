"""Atomic writes: a file (a temporary file in the same folder, flushed and fsynced, then renamed over the
target) and a whole folder (:func:`atomic_folder`: built in a sibling staging folder, swapped in with one rename).

A crash or kill during a save leaves the previous file (or folder) intact (``os.replace`` is atomic on POSIX, and
so is Linux's ``renameat2(RENAME_EXCHANGE)`` of two folders).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

_UMASK = os.umask(0)
os.umask(_UMASK)


def _final_mode(target: Path) -> int:
    """Keep an existing file's permissions; a new file gets the usual 0o666 & ~umask (mkstemp makes 0o600)."""
    try:
        return target.stat().st_mode & 0o777
    except FileNotFoundError:
        return 0o666 & ~_UMASK


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w", encoding: str | None = "utf-8") -> Iterator[IO]:
    """Open a temporary sibling of ``path`` for writing; rename it onto ``path`` only if the block succeeds."""
    binary = "b" in mode
    with staged_file(path) as staged, open(
        staged, mode, encoding=None if binary else encoding, newline=None if binary else ""
    ) as handle:
        yield handle
        handle.flush()  # closed here, then fsynced and renamed by staged_file


@contextlib.contextmanager
def staged_file(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A hidden sibling name of ``path`` (``.<name>.<random>.tmp``) to write a file under while the caller still
    decides whether it may exist: it is fsynced and renamed onto ``path`` (with the permissions ``path`` has, or a
    new file's) if the block succeeds, and removed if the block raises. :func:`atomic_open` writes through it, and
    a program export writes its file there while the checker runs, publishing it only on a pass
    (``pipeline.programs.export``). A writer killed mid-block leaves a hidden ``.tmp``, the kind
    :func:`clean_stale` removes from run folders."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    staged = Path(name)
    try:
        yield staged
        with open(staged, "rb") as written:
            os.fsync(written.fileno())
        os.chmod(staged, _final_mode(target))
        os.replace(staged, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(staged)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as handle:
        handle.write(text)


# ------------------------------------------------------------------------------------------------ whole folders

STAGING_MARK = ".staging-"
"""Name part of a folder being built: ``.<target>.staging-<pid>-<random>`` beside the target."""

_RENAME_EXCHANGE = 2  # <linux/fs.h>: swap two paths atomically (renameat2, Linux ≥ 3.15)
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap the folders ``a`` and ``b`` in one atomic step (Linux ``renameat2(RENAME_EXCHANGE)``); False where the
    platform or file system cannot."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    result = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    return result == 0


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(target: str | os.PathLike[str]) -> list[Path]:
    """Remove what killed writers left beside and inside ``target``: staging folders of processes that are gone,
    and ``.*.tmp`` files of :func:`atomic_open` inside ``target`` not touched for a minute (a live writer's are
    younger); returns what was removed."""
    import shutil
    import time

    folder = Path(target)
    removed: list[Path] = []
    prefix = f".{folder.name}{STAGING_MARK}"
    with contextlib.suppress(FileNotFoundError):
        for entry in folder.parent.iterdir():
            if entry.name.startswith(prefix):
                pid = entry.name[len(prefix):].split("-", 1)[0]
                if pid.isdigit() and not _pid_alive(int(pid)):
                    shutil.rmtree(entry, ignore_errors=True)
                    removed.append(entry)
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        for entry in folder.iterdir():
            if entry.name.startswith(".") and entry.name.endswith(".tmp") and entry.is_file():
                with contextlib.suppress(FileNotFoundError):
                    if time.time() - entry.stat().st_mtime > 60.0:
                        entry.unlink()
                        removed.append(entry)
    return removed


@contextlib.contextmanager
def atomic_folder(
    target: str | os.PathLike[str], keep_others: bool = True, owned: Iterable[str] = ()
) -> Iterator[Path]:
    """Build the new content of folder ``target`` in a sibling staging folder (yielded) and swap it in with one
    atomic rename when the block succeeds: a reader sees the old folder or the new one, never a mix, and a kill at
    any point leaves the old folder whole (issue 21, H2).  The next call removes what a killed one left
    (:func:`clean_stale`).

    ``keep_others``: entries of the old folder the block did not write (a program exported into it, a sensor
    report, the folder's lock file) are hard-linked (files) or copied (folders) into the new one just before the
    swap, so they survive it; ``atomic_open``'s temporary files are not carried over.  Where the platform has no
    atomic exchange, the old folder is moved aside and the new one renamed in (two renames, a gap of
    microseconds instead of one per file)."""
    import secrets
    import shutil

    folder = Path(target)
    owned_names = frozenset(owned)
    folder.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(folder)
    staging = folder.parent / f".{folder.name}{STAGING_MARK}{os.getpid()}-{secrets.token_hex(4)}"
    staging.mkdir()
    try:
        yield staging
        for written in staging.rglob("*"):  # on disk before the swap makes them the folder's content
            if written.is_file() and not written.is_symlink():
                fd = os.open(written, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
        if folder.exists() and keep_others:
            for entry in folder.iterdir():
                destination = staging / entry.name
                if destination.exists() or entry.name in owned_names or (
                    entry.name.startswith(".") and entry.name.endswith(".tmp")
                ):
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.copytree(entry, destination, symlinks=True, copy_function=_link_or_copy)
                else:
                    _link_or_copy(entry, destination)
        if not folder.exists():
            os.rename(staging, folder)
        elif not _exchange(staging, folder):
            aside = folder.parent / f".{folder.name}{STAGING_MARK}{os.getpid()}-old-{secrets.token_hex(4)}"
            os.rename(folder, aside)
            os.rename(staging, folder)
            staging = aside
    finally:
        shutil.rmtree(staging, ignore_errors=True)  # the old content after a swap, the partial new one on error


def _link_or_copy(source: str | os.PathLike[str], destination: str | os.PathLike[str]) -> None:
    import shutil

    try:
        os.link(source, destination, follow_symlinks=False)
    except OSError:
        shutil.copy2(source, destination, follow_symlinks=False)
