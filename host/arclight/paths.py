"""Where the project's files are: the repository root, found from this package or $ARCLIGHT_ROOT; and which
paths are not files to read at all (pipes, sockets, devices)."""

from __future__ import annotations

import os
import stat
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
