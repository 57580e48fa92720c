"""Where the project's files are: the repository root, found from this package or $ARCLIGHT_ROOT."""

from __future__ import annotations

import os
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
