"""Where the project's files are: the repository root, found from this package or $ARCLIGHT_ROOT; which paths
are not files to read at all (pipes, sockets, devices); and writing files so that a failure leaves no half of one."""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import stat
from collections.abc import Callable, Iterator
from pathlib import Path


def repo_root() -> Path:
    """The repository root (the folder holding protocol/ and firmware/)."""
    env = os.environ.get("ARCLIGHT_ROOT")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "protocol" / "SPEC.md").exists():
            return parent
    return Path.cwd()


def firmware_build() -> Path:
    """firmware/build under the repository root."""
    return repo_root() / "firmware" / "build"


def special_file_problem(path: str | os.PathLike, what: str) -> str | None:
    """Why `path` cannot be read as `what` ("a layout file") when it is a pipe (FIFO), socket or device: reading
    one waits for a writer, or never ends. None for a file, a folder, or a missing or unreadable path (its reader
    names those in its own words)."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    kind = "a pipe (FIFO)" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
    why = "may never end" if kind == "a device" else "would wait for a writer"
    return f"{path}: is {kind}, not {what} (reading it {why}); give the file itself"


def write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    """`write(tmp)` into a temporary file beside `path`, then renamed over it: a reader never sees half a file, and
    a failed or interrupted write (a full disk, RLIMIT_FSIZE, Ctrl-C) leaves an existing `path` as it was and no
    temporary file. The temporary name keeps the suffix (cv2.imwrite picks the format from it) and the process id
    (two writers of one file do not share it). What `write` or the rename raised is raised (OSError)."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        write(tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)  # what a failed write left (after the rename there is nothing)


@contextlib.contextmanager
def staged_folder(folder: Path) -> Iterator[Path]:
    """A temporary folder to write a set of files into, moved into `folder` when the block ends without an error.
    A new `folder` is the temporary one renamed (it appears complete or not at all); into an existing one each file
    is renamed over its old self, in subfolders too (os.replace: every file old or new, never partial; files the set
    does not name are left). A failure in the block (or Ctrl-C) removes the temporary folder and leaves `folder` as
    it was."""
    folder = Path(folder)
    existing = folder.is_dir()
    where = folder if existing else folder.parent
    where.mkdir(parents=True, exist_ok=True)
    stage = where / f".{folder.name or 'staged'}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    stage.mkdir()  # made as `folder` would be (mkdtemp's mode, 0700, would become the folder's)
    try:
        yield stage
        if existing:
            _merge(stage, folder)
        else:
            stage.rename(folder)
    finally:
        shutil.rmtree(stage, ignore_errors=True)  # what a failure left (after the moves there is nothing)


def _merge(stage: Path, folder: Path) -> None:
    """Each file under `stage` renamed over its counterpart under `folder`, subfolders merged the same way (a
    folder cannot be renamed over a non-empty one); a subfolder `folder` lacks is renamed in whole."""
    for item in sorted(stage.iterdir()):
        target = folder / item.name
        if item.is_dir() and target.is_dir():
            _merge(item, target)
        else:
            item.replace(target)
