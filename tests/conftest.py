"""Shared test helpers: the repository root, and the firmware builds the tests run against (made once)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from arclight_testkit.build import firmware_make

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root."""
    return ROOT


def sim_toolchain_problem() -> str | None:
    """Why the firmware cannot be built and run in simavr here, or None."""
    for tool in ("make", "avr-gcc", "gcc"):
        if shutil.which(tool) is None:
            return f"{tool} not installed (`make setup`: gcc-avr avr-libc gcc)"
    if not Path("/usr/include/simavr/sim_avr.h").is_file():
        return "libsimavr-dev not installed (`make setup`)"
    if not Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h").is_file():
        return "arduino-core-avr not installed (`make setup`)"
    return None


@pytest.fixture(scope="session")
def sim_built() -> None:
    """The Uno/Nano ELFs and the simavr harness (`make -C firmware all sim`); skips without the toolchain."""
    problem = sim_toolchain_problem()
    if problem:
        pytest.skip(problem)
    firmware_make("all", "sim")


@pytest.fixture(scope="session")
def native_built() -> Path:
    """The firmware's portable code built for the host (`make -C firmware native`); its tools folder."""
    firmware_make("native")
    return FIRMWARE / "build" / "native"
