"""The firmware Makefile run from tests: one make at a time across parallel test workers (pytest-xdist), so
two workers never compile the same objects at once; when `make test` has built everything first, each call
only checks that it is up to date."""

from __future__ import annotations

import fcntl
import subprocess
from pathlib import Path

FIRMWARE = Path(__file__).resolve().parents[3] / "firmware"
LOCK = FIRMWARE / "build" / ".make.lock"


def firmware_make(*targets: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """`make -C firmware TARGETS` under an exclusive lock; fails the caller (AssertionError) with make's
    output when make fails."""
    LOCK.parent.mkdir(parents=True, exist_ok=True)
    with LOCK.open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        proc = subprocess.run(["make", "-C", str(FIRMWARE), *targets], capture_output=True, text=True,
                              timeout=timeout)
    assert proc.returncode == 0, f"make {' '.join(targets)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc
