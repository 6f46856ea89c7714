"""Scratch folders under the system's temporary directory: ``cosim-<kind>-<pid>-<random>``, named
with the pid of the process that made them, so that the folders of a process that died without
removing its own (SIGKILL, a segfaulting FMU) can be told from those of a live one and removed.

The first :func:`new_dir` of a process removes the stale folders: those whose name has exactly
this form, whose pid is no live process, and which are older than :data:`STALE_AFTER_S` (a pid
reused by a new process is rare; its folders would be young); :func:`remove_dirs_of` removes those
of a process known to have ended. Nothing else is ever touched."""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from pathlib import Path

STALE_AFTER_S = 60.0  # [s] a dead process's folder younger than this is kept
# tempfile's random part: 8 characters of "abcdefghijklmnopqrstuvwxyz0123456789_"
NAME = re.compile(r"cosim-(?P<kind>[A-Za-z0-9_.]+)-(?P<pid>[0-9]+)-[a-z0-9_]{8}")
_UNSAFE = re.compile(r"[^A-Za-z0-9_.]")

_cleaned_in: int | None = None  # the pid that has cleaned up (a forked child cleans again)


def new_dir(kind: str) -> Path:
    """A new, empty folder ``$TMPDIR/cosim-<kind>-<pid>-<random>``; the caller removes it. `kind`
    (a component's name, say) keeps letters, digits, '_' and '.', anything else becomes '_'."""
    global _cleaned_in
    if _cleaned_in != os.getpid():
        _cleaned_in = os.getpid()
        remove_stale()
    kind = _UNSAFE.sub("_", kind) or "_"
    return Path(tempfile.mkdtemp(prefix=f"cosim-{kind}-{os.getpid()}-"))


def remove_stale(folder: str | Path | None = None, older_than: float = STALE_AFTER_S) -> list[Path]:
    """Remove the scratch folders of dead processes in `folder` (default: the temporary directory)
    that are older than `older_than` seconds; returns those removed."""
    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir())
    removed = []
    now = time.time()
    for entry, match in _scratch_entries(folder):
        try:
            if now - entry.stat(follow_symlinks=False).st_mtime < older_than:
                continue
        except OSError:  # gone meanwhile
            continue
        if is_alive(int(match["pid"])):
            continue
        shutil.rmtree(entry.path, ignore_errors=True)  # another process may be removing it too
        removed.append(Path(entry.path))
    return removed


def remove_dirs_of(pid: int, folder: str | Path | None = None) -> list[Path]:
    """Remove the scratch folders of process `pid`, which the caller knows has ended (a child that
    crashed, waited for), in `folder` (default: the temporary directory), whatever their age;
    returns those removed."""
    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir())
    removed = []
    for entry, match in _scratch_entries(folder):
        if int(match["pid"]) == pid:
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(Path(entry.path))
    return removed


def _scratch_entries(folder: Path):
    """(entry, name match) of the scratch folders in `folder`: exactly the name's form, a folder
    (not a link to one)."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        match = NAME.fullmatch(entry.name)
        try:
            if match is not None and entry.is_dir(follow_symlinks=False):
                yield entry, match
        except OSError:  # gone meanwhile
            continue


def is_alive(pid: int) -> bool:
    """Whether a process of this pid exists (another user's counts: signalling it is refused). Off
    POSIX every pid counts as alive (os.kill there ends the process), as does a pid <= 0 (no process's)."""
    if os.name != "posix" or pid <= 0:
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OverflowError:  # beyond pid_t: no process has it
        return False
    return True


def publish_folder(target: Path, fill) -> None:
    """Make the folder `target` appear whole, or not at all: `fill(staging)` writes it in a staging folder
    beside it, which is then renamed into place. When another process was first, its folder (whole too)
    stays. The caller removes an incomplete `target` of older code first."""
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name[:16]}-", dir=target.parent))
    try:
        fill(staging)
        try:
            os.replace(staging, target)
        except OSError:  # another process was first
            pass
    finally:
        shutil.rmtree(staging, ignore_errors=True)
