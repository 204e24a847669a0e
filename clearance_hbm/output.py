"""Result folders that are whole or absent.

Every command that writes a result folder checks it before computing (:func:`check_output`)
and writes it through :func:`result_directory`: into a fresh hidden folder beside it, renamed
into place only when every file is written. A rerun replaces the whole set (no file of an
earlier run survives beside the new ones); an interrupt or an error while writing leaves the
earlier result (or nothing) and no partial files. A folder that holds anything but an earlier
result of this program is never replaced: the command refuses it before any work.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from formulation.errors import InputError

MARKER = ".clearance-hbm"  # written in every result folder: what may be replaced


def check_output(path: str | os.PathLike, what: str = "--out") -> Path:
    """The output folder, checked for use before any computation: a non-empty path that is a
    new folder, an empty one, or an earlier result, inside a folder where we may write."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError(f"{what} must name a folder (got an empty path)")
    target = Path(text).absolute()
    cwd = Path.cwd().absolute()
    if target == cwd or target in cwd.parents:
        raise InputError(f"{what} {text} is the current folder or holds it; name a new folder")
    if target.exists():
        if not target.is_dir():
            raise InputError(f"{what} {text} exists and is not a folder")
        if any(target.iterdir()) and not (target / MARKER).is_file():
            raise InputError(f"{what} {text} holds files that are not a clearance-hbm result; "
                             "name a new or empty folder")
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = tempfile.mkdtemp(prefix=f".{target.name}.probe-", dir=parent)
        os.rmdir(probe)
    except OSError as exc:
        raise InputError(f"{what} {text}: cannot write in {parent} ({exc.strerror or exc})"
                         ) from None
    return target


@contextlib.contextmanager
def result_directory(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh folder to write the result into; on success it replaces ``path``
    whole, on any exception it is removed and ``path`` is left as it was."""
    target = check_output(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    try:
        yield tmp
        (tmp / MARKER).write_text("a clearance-hbm result folder; replaced whole by a rerun\n")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if target.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.rmdir(old)
        os.replace(target, old)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


IMAGE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def check_file_output(path: str | os.PathLike, what: str,
                      suffixes: tuple[str, ...] = IMAGE_SUFFIXES) -> Path:
    """A single output file (a plot by default), checked before any computation."""
    text = os.fspath(path)
    if not text.strip():
        raise InputError(f"{what} must name a file (got an empty path)")
    target = Path(text).absolute()
    if target.is_dir():
        raise InputError(f"{what} {text} is a folder; name a file")
    if suffixes and target.suffix.lower() not in suffixes:
        raise InputError(f"{what} {text}: the file type must be one of "
                         f"{', '.join(suffixes)} (got {target.suffix or 'none'!r})")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.probe-", dir=target.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{what} {text}: cannot write in {target.parent} "
                         f"({exc.strerror or exc})") from None
    if target.exists() and not os.access(target, os.W_OK):
        raise InputError(f"{what} {text} is not writable")
    return target
