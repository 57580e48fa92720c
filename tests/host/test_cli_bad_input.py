"""Every `arclight` command against bad input: one clear line on stderr, a non-zero exit, nothing lost.

The developers' guide: "No traceback ever reaches a user ... each gets one clear line and a non-zero exit", and a
failed write leaves what was there. Run through the real entry point `arclight.cli.main`, stderr caught at the
file descriptor (capfd), so what C libraries print themselves (libpng, libjpeg, OpenCV's log) counts as well; the
console script itself where the process matters (a file-size limit, the installed entry point).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from arclight.cli import main
from arclight.studies.scenes import s1_sample

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of bad inputs next to good ones: a pipe, a binary, images cut short, a layout and observations."""
    d = tmp_path_factory.mktemp("bad")
    os.mkfifo(d / "fifo")
    (d / "folder").mkdir()
    (d / "binary").write_bytes(bytes(range(256)) * 8)
    shutil.copy(ROOT / "docs" / "site-layout.toml", d / "layout.toml")
    (d / "bad-layout.toml").write_text((d / "layout.toml").read_text().replace("radius_mm = 35", 'radius_mm = "35"'))
    noise = (np.random.default_rng(1).random((480, 640)) * 255).astype(np.uint8)
    png, jpg = (cv2.imencode(ext, noise)[1].tobytes() for ext in (".png", ".jpg"))
    (d / "capture.png").write_bytes(png)
    (d / "cut.png").write_bytes(png[: len(png) // 2])  # libpng: "Read Error"
    (d / "signature.png").write_bytes(png[:8])  # OpenCV's log: "readHeader IHDR chunk shall be first"
    (d / "photo.heic").write_bytes(b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic" + bytes(200))  # an iPhone's
    (d / "cut.jpg").write_bytes(jpg[: len(jpg) // 2])  # libjpeg: "Premature end of JPEG file", rows filled grey
    (d / "calib.yaml").write_text("%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n"
                                  "   dt: d\n   data: [ 1, 0, abc\n")
    for name in ("deep.json", "deep.toml", "deep.yaml", "side/capture.json"):  # parsers recurse per level
        (d / name).parent.mkdir(exist_ok=True)
        (d / name).write_text(("a = " if name.endswith("toml") else "") + "[" * 100_000)
    (d / "side" / "capture.png").write_bytes(png)
    pose = {"t_c_w": [0.9, 0.9, 1.27], "R_c_w": np.eye(3).tolist(), "aim_m": [0.9, 0.9, 2.84], "ids": ["1", "2"]}
    for name, change in (("plan-s1.json", {}), ("plan-bad-R.json", {"R_c_w": (2 * np.eye(3)).tolist()})):
        (d / name).write_text(json.dumps({"schema": "arclight.survey-plan/1", "poses": [{**pose, **change}]}))
    (d / "plan-bad-pairs.json").write_text(json.dumps({"schema": "arclight.survey-plan/1", "pairs": 0,
                                                       "poses": [{**pose, "fringe_captures": 3}]}))
    obs = s1_sample(1, 0).obs.to_dict()
    (d / "obs.json").write_text(json.dumps(obs))
    obs["camera"]["fx_px"] = math.nan  # json writes NaN; the camera refuses it
    (d / "nan-obs.json").write_text(json.dumps(obs))
    return d


# (argv with {d} for the folder above, a fragment the one line must hold); every case exits 2
CASES = {
    "unknown command": (["nosuch"], "invalid choice"),
    "encode --settings pipe": (["encode", "--settings", "{d}/fifo"], "is a pipe (FIFO), not a settings file"),
    "encode --settings device": (["encode", "--settings", "/dev/zero"], "is a device, not a settings file (reading it"
                                 " may never end)"),
    "encode --settings binary": (["encode", "--settings", "{d}/binary"], "not a JSON text file"),
    "decode image signature only": (["decode", "{d}/signature.png"], "readHeader IHDR chunk shall be first"),
    "decode image cut PNG": (["decode", "{d}/cut.png"], "libpng error: Read Error"),
    "decode image cut JPEG": (["decode", "{d}/cut.jpg"], "truncated JPEG (libjpeg: Premature end of JPEG file)"),
    "decode image pipe": (["decode", "{d}/fifo"], "fifo: is a pipe (FIFO), not an image file"),
    "locate HEIC photo": (["locate", "{d}/photo.heic", "--map", "s2"], "a HEIF/HEIC photo, which OpenCV does not"),
    "decode --camera OpenCV YAML": (["decode", "{d}/capture.png", "--camera", "{d}/calib.yaml"],
                                    "not a calibration OpenCV can read (parseValue"),
    "decode --camera pipe": (["decode", "{d}/capture.png", "--camera", "{d}/fifo"], "not a camera file"),
    "decode --camera nested deep": (["decode", "{d}/capture.png", "--camera", "{d}/deep.yaml"], "nested too deeply"),
    "decode sidecar nested deep": (["decode", "{d}/side/capture.png"], "the capture sidecar is not valid"),
    "decode --map folder": (["decode", "{d}/capture.png", "--map", "{d}/folder"], "is a folder"),
    "decode --file pipe": (["decode", "--file", "{d}/fifo"], "is a pipe (FIFO), not a chips text file"),
    "decode --file folder": (["decode", "--file", "{d}/folder"], "Is a directory; give a text file of chips"),
    "decode --observations-out missing folder": (
        ["decode", "{d}/capture.png", "--observations-out", "{d}/nowhere/obs.json"], "folder {d}/nowhere does not"),
    "decode --schedule nan": (["decode", "{d}/capture.png", "--schedule", "nan"], "see `arclight decode --help`"),
    "locate pipe": (["locate", "{d}/fifo", "--map", "s1"], "not an observations file or an image"),
    "locate missing image": (["locate", "{d}/none.png", "--map", "s2", "--walking"], "image {d}/none.png not found"),
    "locate nan fx_px": (["locate", "{d}/nan-obs.json", "--map", "s1"], "fx_px and fy_px must be positive"),
    "locate --map pipe": (["locate", "{d}/obs.json", "--map", "{d}/fifo"], "not a map file"),
    "locate --map bad layout": (["locate", "{d}/obs.json", "--map", "{d}/bad-layout.toml"],
                                "--map: {d}/bad-layout.toml:"),
    "render --tilt nan": (["render", "--out", "{d}/r", "--tilt", "nan"], "--tilt: expected a finite number"),
    "render --seed -1": (["render", "--out", "{d}/r", "--seed", "-1"], "--seed: expected a whole number >= 0"),
    "render --camera pipe": (["render", "--out", "{d}/r", "--camera", "{d}/fifo"], "not a camera file"),
    "render --plan missing": (["render", "--out", "{d}/r", "--plan", "{d}/none.json"], "cannot read it (No such"),
    "render --plan binary": (["render", "--out", "{d}/r", "--plan", "{d}/binary"], "not a JSON text file"),
    "render --plan pipe": (["render", "--out", "{d}/r", "--plan", "{d}/fifo"], "not a survey plan file"),
    "render --plan a map": (["render", "--out", "{d}/r", "--plan", "{d}/obs.json"],
                            "schema: expected 'arclight.survey-plan/1'"),
    "render --plan not a rotation": (["render", "--out", "{d}/r", "--plan", "{d}/plan-bad-R.json"],
                                     "poses[0].R_c_w: not a rotation"),
    "render --plan with 0 pairs": (["render", "--out", "{d}/r", "--plan", "{d}/plan-bad-pairs.json"],
                                   "pairs and poses[].fringe_captures: expected whole numbers >= 1"),
    "render --plan and --pose": (["render", "--out", "{d}/r", "--plan", "{d}/plan-s1.json", "--pose", "1,1,1"],
                                 "drop --pose, --tilt and --yaw"),
    "render --plan of another site": (["render", "--out", "{d}/r", "--plan", "{d}/plan-s1.json"],
                                      "luminaires 1, 2 are not in site s2"),
    "render --site missing": (["render", "--out", "{d}/r", "--site", "{d}/none.toml"], "none.toml: not found"),
    "render --site bad layout": (["render", "--out", "{d}/r", "--site", "{d}/bad-layout.toml"],
                                 "radius_mm: expected an integer"),
    "plan-survey --min-rows -1": (["plan-survey", "--map", "s1", "--min-rows", "-1"],
                                  "--min-rows: expected a whole number >= 0"),
    "plan-survey --schedule text": (["plan-survey", "--map", "s1", "--schedule", "long"],
                                    "expected BURST,CHUNK[,RATE[,RECORD]]"),
    "plan-survey --schedule, no controller": (["plan-survey", "--map", "s5", "--schedule", "255,2"],
                                              "no luminaire of s5 can be a provisioned one"),
    "plan-survey --pairs 0": (["plan-survey", "--map", "s1", "--pairs", "0"], "--pairs: expected a whole number >= 1"),
    "provision layout pipe": (["provision", "{d}/fifo", "--check"], "not a layout file"),
    "provision port a folder": (["provision", "{d}/layout.toml", "--id", "201", "--port", "{d}/folder"],
                                "it is a folder, not a serial device"),
    "provision layout JSON nested deep": (["provision", "{d}/deep.json", "--check"], "nested too deeply"),
    "provision layout TOML nested deep": (["provision", "{d}/deep.toml", "--check"], "nested too deeply"),
    "provision --id text": (["provision", "{d}/layout.toml", "--id", "x"], "argument --id: invalid int value"),
    "sim --elf host ELF": (["sim", "board", "--elf", sys.executable], "an ELF for another processor"),
    "sim --duration-ms nan": (["sim", "board", "--duration-ms", "nan"], "--duration-ms: expected a finite"),
    "sim --eeprom a text file": (["sim", "board", "--no-wait", "--duration-ms", "1", "--eeprom", "{d}/obs.json"],
                                 "not an ATmega328P EEPROM image (1024 bytes)"),
    "sim --eeprom unwritable": (["sim", "board", "--eeprom", "/sys/kernel/arclight.eep"], "cannot write in /sys"),
    "commission unknown URL": (["commission", "{d}/layout.toml", "--out", "{d}/c", "--port", "foo://x"],
                               "protocol 'foo' not known"),
    "commission sim:// ELF missing": (
        ["commission", "{d}/layout.toml", "--out", "{d}/c", "--port", "sim://?elf={d}/none.elf"], "is not a file"),
    "commission --out unwritable": (["commission", "{d}/layout.toml", "--out", "/sys/kernel/arclight-c", "--port",
                                     "sim://"], "cannot create /sys/kernel/arclight-c"),
    "commission --timeout inf": (["commission", "{d}/layout.toml", "--dry-run", "--timeout", "inf"], "> 0, got 'inf'"),
    "console --timeout nan": (["console", "loop://", "--timeout", "nan"], "--timeout: expected a finite number"),
    "console missing port": (["console", "/dev/ttyNOPE"], "cannot open /dev/ttyNOPE: no such port"),
    "status --watch inf": (["status", "loop://", "--watch", "inf"], "--watch: expected a finite number"),
    "flash --attempts text": (["flash", "--board", "uno", "--attempts", "x"], "invalid int value: 'x'"),
    "map export bad layout": (["map", "export", "{d}/bad-layout.toml"], "radius_mm: expected an integer"),
    "map export --png folder": (["map", "export", "{d}/layout.toml", "--json", "{d}/m.json", "--png", "{d}/folder"],
                                "give a file name ending in .png"),
    "vectors --write under a file": (["vectors", "--write", "--dir", "{d}/binary/v"], "cannot write the vectors"),
    "demo --seed -1": (["demo", "--seed", "-1"], "--seed: expected a whole number >= 0"),
    "render --turn -1": (["render", "--turn=-1", "--out", "{d}/r"], "--turn: expected a finite number >= 0"),
    "render --turn 1000": (["render", "--turn", "1000", "--out", "{d}/r"], "at most 360 deg/s"),
    "render --walk nan": (["render", "--walk", "nan", "--out", "{d}/r"], "--walk: expected a finite number"),
    "render --no-gyro alone": (["render", "--no-gyro", "--out", "{d}/r"], "--no-gyro: give --turn too"),
    "render --no-accel alone": (["render", "--no-accel", "--out", "{d}/r"], "--no-accel: give --walk too"),
    "study --seed -1": (["study", "fig8", "--seed", "-1"], "--seed: expected a whole number >= 0"),
}


def _one_line(code: int, err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    return lines[0]


class Hung(BaseException):
    """A command still reading after its deadline (a pipe with no writer): past main's own handlers."""


@contextlib.contextmanager
def deadline(seconds: int) -> Iterator[None]:
    """A hang (a reader blocked on the pipe) becomes a failure of the test, not of the whole run."""
    def hung(signum: int, frame: object) -> None:
        raise Hung(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_gets_one_line_and_exit_2(case: str, d: Path, capfd: pytest.CaptureFixture[str]) -> None:
    argv, fragment = CASES[case]
    with deadline(20):
        code = main([a.format(d=d) for a in argv])
    line = _one_line(code, capfd.readouterr().err)
    assert code == 2, line
    assert fragment.format(d=d) in line, line
    assert not (d / "c").exists() and not (d / "r").exists()  # nothing made for a command refused


def test_unreadable_files_are_named(d: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """/proc/1/mem cannot be read even by root: each reader says so in one line."""
    if os.access("/proc/1/mem", os.R_OK) and Path("/proc/1/mem").exists():
        try:
            Path("/proc/1/mem").read_bytes()
        except OSError:
            pass
        else:
            pytest.skip("/proc/1/mem is readable here")
    for argv in (["encode", "--settings", "/proc/1/mem"], ["decode", "/proc/1/mem"], ["provision", "/proc/1/mem"],
                 ["locate", "/proc/1/mem", "--map", "s1"], ["decode", "{d}/capture.png", "--camera", "/proc/1/mem"]):
        code = main([a.format(d=d) for a in argv])
        line = _one_line(code, capfd.readouterr().err)
        assert code == 2 and "/proc/1/mem" in line and ("denied" in line or "Permission" in line), line


def test_a_failed_command_leaves_existing_outputs_as_they_were(d: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """A bad layout, a corrupt capture: the map and the observations written before are untouched."""
    old = b'{"kept": true}\n'
    for name in ("map.json", "obs-out.json"):
        (d / name).write_bytes(old)
    assert main(["provision", str(d / "bad-layout.toml"), "--check", "--map-out", str(d / "map.json")]) == 2
    assert main(["decode", str(d / "cut.jpg"), "--observations-out", str(d / "obs-out.json")]) == 2
    assert [(d / n).read_bytes() for n in ("map.json", "obs-out.json")] == [old, old]
    capfd.readouterr()


def _limit_file_size(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))  # writes beyond it fail (EFBIG): a disk full


def test_a_write_cut_short_leaves_the_old_floor_plan(d: Path, tmp_path: Path) -> None:
    """`map export` with the process's file size limit below the plan's size: the write fails half-way (as on a
    full disk); the plan there before is kept whole, no temporary file is left, one line says why. On a machine
    where matplotlib has no font cache yet (a fresh one: CI's first run), as its building fails too: fontconfig's
    and matplotlib's complaints about their caches once came before that line."""
    old = d / "capture.png"  # any earlier file standing where the plan goes
    out = tmp_path / "out"
    out.mkdir()
    plan, json_map = out / "plan.png", out / "map.json"
    shutil.copy(old, plan)
    fresh = {**os.environ, "MPLCONFIGDIR": str(tmp_path / "mpl"), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-m", "arclight.cli", "map", "export", str(d / "layout.toml"), "--json",
                           str(json_map), "--png", str(plan)], capture_output=True, text=True, timeout=120,
                          preexec_fn=lambda: _limit_file_size(20_000), env=fresh)
    line = _one_line(proc.returncode, proc.stderr)
    assert proc.returncode == 2 and f"cannot write {plan}: File too large" in line, line
    assert plan.read_bytes() == old.read_bytes()
    assert sorted(p.name for p in out.iterdir()) == ["map.json", "plan.png"]


def test_the_installed_command_prints_one_line_for_a_corrupt_png(d: Path) -> None:
    """The known defect: OpenCV's own `readHeader` log line came before arclight's; now it is inside it."""
    arclight = Path(sys.executable).with_name("arclight")
    proc = subprocess.run([str(arclight), "decode", str(d / "signature.png")], capture_output=True, text=True,
                          timeout=120)
    line = _one_line(proc.returncode, proc.stderr)
    assert proc.returncode == 2 and line.startswith("arclight: error: ") and "readHeader" in line, line


def test_an_unforeseen_error_is_one_line_with_exit_70(monkeypatch: pytest.MonkeyPatch,
                                                       capfd: pytest.CaptureFixture[str]) -> None:
    """The last nets: an exception no check caught is one line naming it as arclight's bug, exit 70; Ctrl-C where
    a command does not handle it is `arclight: interrupted`, exit 130."""
    import arclight.commands.ports as ports

    def broken(args: object) -> int:
        raise RuntimeError("list_ports failed\nsecond line")

    monkeypatch.setattr(ports, "run", broken)
    code = main(["ports"])
    line = _one_line(code, capfd.readouterr().err)
    assert code == 70 and "internal error: RuntimeError: list_ports failed (a bug" in line, line
    monkeypatch.setenv("ARCLIGHT_TRACEBACK", "1")
    with pytest.raises(RuntimeError):
        main(["ports"])

    def interrupted(args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(ports, "run", interrupted)
    code = main(["ports"])
    assert code == 130 and _one_line(code, capfd.readouterr().err) == "arclight: interrupted"


def test_an_image_is_refused_in_its_own_words_with_no_stderr_at_all(d: Path) -> None:
    """A process without fd 2 (a daemon's): catching the decoder's lines must not itself fail."""
    code = ("import os; os.close(2)\nfrom arclight.receiver.image.load import ImageError, load_image\n"
            f"try:\n    load_image({str(d / 'cut.png')!r})\nexcept ImageError as exc:\n    print(exc)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "truncated or corrupt image" in proc.stdout, proc.stdout + proc.stderr


@pytest.fixture()
def hangs_up() -> Iterator[str]:
    """A socket:// port whose far end accepts and closes at once: a controller unplugged as the port opens."""
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        with contextlib.suppress(OSError):
            while True:
                server.accept()[0].close()

    threading.Thread(target=serve, daemon=True).start()
    yield f"socket://127.0.0.1:{server.getsockname()[1]}"
    server.close()


@pytest.mark.parametrize("argv", [["console"], ["status"], ["provision", "{d}/layout.toml", "--id", "201", "--port"]])
def test_a_port_that_hangs_up_is_said_in_one_line(argv: list[str], d: Path, hangs_up: str,
                                                 monkeypatch: pytest.MonkeyPatch,
                                                 capfd: pytest.CaptureFixture[str]) -> None:
    """The port opens, then fails on the first read: `the port failed ...`, never an internal error."""
    monkeypatch.setattr(sys, "stdin", io.StringIO("GET id\n"))
    code = main([a.format(d=d) for a in argv] + [hangs_up])
    out, err = capfd.readouterr()
    said = out if argv == ["status"] else _one_line(code, err)  # status reports each port on stdout, exit 1
    assert "the port failed" in said and "Traceback" not in err, out + err
    assert code == (1 if argv == ["status"] else 2), out + err
