"""The library's readers and writers, called directly (a notebook, a script, a study), lose nothing and never hang.

Readers: a pipe (FIFO), a socket, a device (/dev/zero) or a folder is refused with the reader's own error in one
line before it is opened (`paths.special_file_problem`). A FIFO read runs in a thread: without the guard it blocks,
and the test opens the FIFO's write end to let it end at EOF and fails. /dev/zero is read in a subprocess whose
address space is capped: without the guard the read fails with MemoryError instead of running the machine out.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from arclight.board.simboard import SimBoardError, read_waveform
from arclight.camera import CameraFileError, load_camera, preset
from arclight.positioning.map import MapError, load_map
from arclight.positioning.observations import ObservationsError, load_observations
from arclight.receiver.image.colours import load_colour
from arclight.receiver.image.load import ImageError, load_image

ROOT = Path(__file__).resolve().parents[2]

# reader, its error type, what its one line calls the file it wants
READERS: dict[str, tuple[Callable[[Path], object], type[Exception], str]] = {
    "load_map": (load_map, MapError, "not a map file"),
    "load_observations": (load_observations, ObservationsError, "not an observations file"),
    "load_camera": (load_camera, CameraFileError, "not a camera file"),
    "load_image": (load_image, ImageError, "not an image file"),
    "load_colour": (lambda p: load_colour(p, preset("s5")), ImageError, "not an image file"),
    "read_waveform": (read_waveform, SimBoardError, "not a pin record"),
}


def _raised_on_fifo(read: Callable[[Path], object], fifo: Path) -> BaseException | None:
    """`read(fifo)` in a thread, and what it raised; a read still blocked after 2 s (no guard) is let go at EOF by
    opening and closing the write end, and the test fails."""
    raised: list[BaseException] = []

    def call() -> None:
        try:
            read(fifo)
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            raised.append(exc)

    reader = threading.Thread(target=call, daemon=True)
    reader.start()
    reader.join(2.0)
    if reader.is_alive():
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))  # the reader waits in open(): it now reads EOF
        reader.join(10.0)
        pytest.fail(f"the reader blocked on the FIFO {fifo}")
    return raised[0] if raised else None


@pytest.mark.parametrize("name", READERS)
def test_a_reader_refuses_a_fifo_without_blocking(name: str, tmp_path: Path) -> None:
    read, error, what = READERS[name]
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    exc = _raised_on_fifo(read, fifo)
    assert isinstance(exc, error), repr(exc)
    line = str(exc)
    assert "\n" not in line and f"{fifo}: is a pipe (FIFO), {what}" in line and "give the file itself" in line, line


_ZERO_SCRIPT = """
import json, resource, sys
resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))  # an unguarded read of /dev/zero: MemoryError, not OOM
sys.path.insert(0, sys.argv[1])
from test_library_io import READERS
out = {}
for name, (read, error, what) in READERS.items():
    try:
        read("/dev/zero")
        out[name] = ["returned", ""]
    except BaseException as exc:
        out[name] = [type(exc).__name__, str(exc)]
print(json.dumps(out))
"""


def test_every_reader_refuses_dev_zero() -> None:
    proc = subprocess.run([sys.executable, "-c", _ZERO_SCRIPT, str(Path(__file__).parent)], capture_output=True,
                          text=True, timeout=30)  # unguarded, np.loadtxt reads /dev/zero on and on: it fails then
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout)
    for name, (_, error, what) in READERS.items():
        kind, line = got[name]
        assert kind == error.__name__ and f"/dev/zero: is a device, {what} (reading it may never end)" in line, (
            name, kind, line)


@pytest.mark.parametrize("name", READERS)
def test_a_reader_refuses_a_folder_in_one_line(name: str, tmp_path: Path) -> None:
    read, error, _ = READERS[name]
    with pytest.raises(error) as caught:
        read(tmp_path)
    assert "is a folder" in str(caught.value) and "\n" not in str(caught.value), str(caught.value)


def test_a_reader_refuses_a_socket(tmp_path: Path) -> None:
    path = tmp_path / "map.sock"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        with pytest.raises(MapError, match=r"map.sock: is a socket, not a map file"):
            load_map(path)
