"""The library's readers and writers, called directly (a notebook, a script, a study), lose nothing and never hang.

Readers: a pipe (FIFO), a socket, a device (/dev/zero) or a folder is refused with the reader's own error in one
line before it is opened (`paths.special_file_problem`). A FIFO read runs in a thread: without the guard it blocks,
and the test opens the FIFO's write end to let it end at EOF and fails. /dev/zero is read in a subprocess whose
address space is capped: without the guard the read fails with MemoryError instead of running the machine out.
Writers: made to fail half-way (RLIMIT_FSIZE as on a full disk, or a write that raises after the first file); the
old outputs are left whole, and no partial or temporary file is left behind.
"""

from __future__ import annotations

import errno
import json
import os
import re
import resource
import shutil
import socket
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from arclight.board.simboard import SimBoardError, read_waveform
from arclight.camera import CameraFileError, load_camera, preset
from arclight.cli import main
from arclight.paths import staged_folder, write_atomic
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


def _on_fifo(call: Callable[[Path], object], fifo: Path) -> object:
    """`call(fifo)` in a thread: what it returned or raised; a call still blocked after 2 s (no guard) is let go at EOF
    by opening and closing the write end, and the test fails."""
    ended: list[object] = []

    def run() -> None:
        try:
            ended.append(call(fifo))
        except BaseException as exc:  # noqa: BLE001 - handed to the test
            ended.append(exc)

    caller = threading.Thread(target=run, daemon=True)
    caller.start()
    caller.join(2.0)
    if caller.is_alive():
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))  # the reader waits in open(): it now reads EOF
        caller.join(10.0)
        pytest.fail(f"the reader blocked on the FIFO {fifo}")
    return ended[0]


@pytest.mark.parametrize("name", READERS)
def test_a_reader_refuses_a_fifo_without_blocking(name: str, tmp_path: Path) -> None:
    read, error, what = READERS[name]
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    exc = _on_fifo(read, fifo)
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


@pytest.mark.parametrize(("content", "why"), [(b"cycle,portb,pd7\n1,x,0\n", "could not convert string 'x'"),
                                           (bytes(range(256)), "'utf-8' codec can't decode"), (None, "no such file")])
def test_read_waveform_refuses_a_bad_record_in_one_line(content: bytes | None, why: str, tmp_path: Path) -> None:
    path = tmp_path / "pins.csv"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(SimBoardError, match=f"^{re.escape(str(path))}: (not a|cannot read the) pin record.*{why}"
                       ) as caught:
        read_waveform(path)
    assert "\n" not in str(caught.value)


def test_vectors_check_names_a_fifo_without_blocking(tmp_path: Path) -> None:
    from arclight.protocol.vectors import check

    shutil.copytree(ROOT / "protocol" / "vectors", tmp_path / "v")
    fifo = tmp_path / "v" / "crc.json"
    fifo.unlink()
    os.mkfifo(fifo)
    assert _on_fifo(lambda _: check(tmp_path / "v"), fifo) == [
        f"{fifo}: is a pipe (FIFO), not a vector file (reading it would wait for a writer); give the file itself"]


def test_a_reader_refuses_a_socket(tmp_path: Path) -> None:
    path = tmp_path / "map.sock"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        with pytest.raises(MapError, match=r"map.sock: is a socket, not a map file"):
            load_map(path)


# writers


def test_write_atomic_keeps_the_suffix_opencv_picks_the_format_from(tmp_path: Path) -> None:
    path = tmp_path / "plan.jpg"
    img = np.full((8, 8), 128, np.uint8)
    write_atomic(path, lambda tmp: cv2.imwrite(str(tmp), img) or pytest.fail(f"cv2.imwrite {tmp} failed"))
    assert path.read_bytes().startswith(b"\xff\xd8\xff") and os.listdir(tmp_path) == ["plan.jpg"]


@pytest.mark.parametrize("failure", [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()])
def test_write_atomic_cut_short_leaves_the_old_file(failure: BaseException, tmp_path: Path) -> None:
    path = tmp_path / "map.json"
    path.write_text("old\n")

    def half_then_fail(tmp: Path) -> None:
        tmp.write_text('{"half":')
        raise failure

    with pytest.raises(type(failure)):
        write_atomic(path, half_then_fail)
    assert path.read_text() == "old\n" and os.listdir(tmp_path) == ["map.json"]


def test_staged_folder_cut_short_while_moving_leaves_each_file_old_or_new(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """A failure between two renames into an existing folder: one file is new, the other old, neither partial; the
    staged rest is removed."""
    out = tmp_path / "out"
    out.mkdir()
    for name in ("a.txt", "b.txt"):
        (out / name).write_text("old")
    rename = Path.replace
    moved: list[Path] = []

    def replace_once(self: Path, target: Path) -> Path:
        if moved:
            raise KeyboardInterrupt
        moved.append(target)
        return rename(self, target)

    monkeypatch.setattr(Path, "replace", replace_once)
    with pytest.raises(KeyboardInterrupt), staged_folder(out) as stage:
        for name in ("a.txt", "b.txt"):
            (stage / name).write_text("new")
    assert [(out / n).read_text() for n in ("a.txt", "b.txt")] == ["new", "old"]
    assert sorted(os.listdir(out)) == ["a.txt", "b.txt"]


def test_staged_folder_merges_subfolders_into_an_existing_one(tmp_path: Path) -> None:
    """`render --plan` again into its --out: the staged pose-K folders are merged file by file into the ones there
    (a folder cannot be renamed over a non-empty one), a new one is moved in whole, other files are left."""
    out = tmp_path / "out"
    (out / "pose-0").mkdir(parents=True)
    (out / "pose-0" / "a.png").write_text("old")
    (out / "pose-0" / "keep.txt").write_text("mine")
    with staged_folder(out) as stage:
        for sub in ("pose-0", "pose-1"):
            (stage / sub).mkdir()
            (stage / sub / "a.png").write_text("new")
    got = [(out / p).read_text() for p in ("pose-0/a.png", "pose-0/keep.txt", "pose-1/a.png")]
    assert got == ["new", "mine", "new"]
    assert sorted(os.listdir(out)) == ["pose-0", "pose-1"]


def _limit_file_size(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # writes beyond it fail (EFBIG): a disk full


def _vectors_write(directory: Path) -> subprocess.CompletedProcess[str]:
    """`arclight vectors --write` with files over 50 kB refused (console.json, the 10th of 11, is 85 kB)."""
    return subprocess.run([sys.executable, "-m", "arclight.cli", "vectors", "--write", "--dir", str(directory)],
                          capture_output=True, text=True, timeout=120, preexec_fn=lambda: _limit_file_size(50_000))


def test_vectors_write_cut_short_leaves_the_old_set(tmp_path: Path) -> None:
    old = tmp_path / "vectors"
    shutil.copytree(ROOT / "protocol" / "vectors", old)
    for path in old.glob("*.json"):
        path.write_text(f'{{"old": "{path.name}"}}\n')
    before = {p.name: p.read_bytes() for p in old.iterdir()}
    proc = _vectors_write(old)
    assert proc.returncode == 2 and f"cannot write the vectors into {old}: File too large" in proc.stderr, proc.stderr
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before  # no vector half new, no temporary folder
    new = tmp_path / "new"
    assert _vectors_write(new).returncode == 2 and os.listdir(tmp_path) == ["vectors"]  # no half a set as `new`


@pytest.fixture(scope="module")
def small_camera(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """S2's camera cut to 320 x 240 px, so a render takes a fraction of a second."""
    path = tmp_path_factory.mktemp("camera") / "small.json"
    path.write_text(json.dumps({"schema": "arclight.camera/1", "base": "s2", "image_width": 320, "image_height": 240,
                                "camera_matrix": [[250, 0, 160], [0, 250, 120], [0, 0, 1]]}))
    return path


def _render(out: Path, camera: Path) -> int:
    """Three captures of S5 (its square-wave beacons are quick to make) on the small camera."""
    return main(["render", "--site", "s5", "--out", str(out), "--camera", str(camera), "--pairs", "1", "--singles",
                 "1"])


def _fail_after_first_image(monkeypatch: pytest.MonkeyPatch) -> None:
    """The session's second image write fails as on a full disk (after the first image and sidecar were written)."""
    from arclight.capture import session

    encode, calls = session.encode_image, []

    def encode_or_fail(*args: object) -> bytes:
        calls.append(1)
        if len(calls) > 1:
            raise OSError(errno.ENOSPC, "No space left on device")
        return encode(*args)

    monkeypatch.setattr(session, "encode_image", encode_or_fail)


def test_render_cut_short_leaves_no_half_folder_and_the_old_captures(tmp_path: Path, small_camera: Path,
                                                                     monkeypatch: pytest.MonkeyPatch,
                                                                     capfd: pytest.CaptureFixture[str]) -> None:
    old = tmp_path / "old"
    assert _render(old, small_camera) == 0
    printed = capfd.readouterr().out
    before = {p.name: p.read_bytes() for p in old.iterdir()}
    assert len(before) == 6 and printed.count(f"{old}/capture-") == 3  # 3 images and their sidecars, named in --out
    _fail_after_first_image(monkeypatch)
    new = tmp_path / "new"
    assert _render(new, small_camera) == 2
    assert f"cannot write into {new}: No space left on device" in capfd.readouterr().err
    assert os.listdir(tmp_path) == ["old"]  # no `new` with one capture of three, no temporary folder
    assert _render(old, small_camera) == 2
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before


def test_demo_save_cut_short_leaves_no_half_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                   capfd: pytest.CaptureFixture[str]) -> None:
    """The loopback's save fails after its first file (as `loopback._save` says it): no --save folder is left, and
    the one line names --save, not the temporary folder."""
    import arclight.loopback as loopback

    def save_one_then_fail(save_dir: Path | None = None, **kwargs: object) -> None:
        assert save_dir is not None
        (save_dir / "capture-000-long.png").write_bytes(b"\x89PNG")
        raise loopback.LoopbackError(f"cannot write into {save_dir}: No space left on device")

    monkeypatch.setattr(loopback, "run_loopback", save_one_then_fail)
    save = tmp_path / "caps"
    assert main(["demo", "--firmware", "native", "--save", str(save)]) == 2
    assert capfd.readouterr().err.strip() == f"arclight: error: cannot write into {save}: No space left on device"
    assert os.listdir(tmp_path) == []
