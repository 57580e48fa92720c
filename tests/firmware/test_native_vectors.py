"""The firmware's portable protocol code passes every protocol test vector (native build), and the vector
check is a real check: a corrupted copy of a vector file makes the test program fail and name the case."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from arclight_testkit.build import firmware_make

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
VECTORS = ROOT / "protocol" / "vectors"
TEST_VECTORS = FIRMWARE / "build" / "native" / "test_vectors"
TEST_PROPERTIES = FIRMWARE / "build" / "native" / "test_properties"
COUNT_LINE = re.compile(r"^(\d+) passed, (\d+) failed$", re.MULTILINE)

pytestmark = pytest.mark.skipif(
    shutil.which("make") is None or shutil.which("g++") is None
    or not Path("/usr/include/nlohmann/json.hpp").is_file(),
    reason="needs make, g++ and nlohmann-json3-dev",
)


@pytest.fixture(scope="module")
def built() -> Path:
    """`make -C firmware native` once for the module; returns the test program."""
    firmware_make("native")
    assert TEST_VECTORS.is_file(), f"{TEST_VECTORS} was not built"
    return TEST_VECTORS


def _run(program: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(program), *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def _counts(stdout: str) -> tuple[int, int]:
    found = COUNT_LINE.findall(stdout)
    assert found, f"no 'N passed, M failed' line in:\n{stdout}"
    assert stdout.rstrip().splitlines()[-1] == f"{found[-1][0]} passed, {found[-1][1]} failed"
    return int(found[-1][0]), int(found[-1][1])


def _case_count() -> int:
    return sum(len(json.loads(p.read_text())["cases"]) for p in sorted(VECTORS.glob("*.json")))


def test_every_vector_case_passes(built: Path) -> None:
    proc = _run(built, str(VECTORS))
    passed, failed = _counts(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert failed == 0, proc.stdout
    assert passed == _case_count(), f"{passed} cases checked, the vector files hold {_case_count()}"


def test_vectors_found_from_the_repository_root(built: Path) -> None:
    proc = _run(built, cwd=ROOT)  # no argument: protocol/vectors relative to the cwd
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert _counts(proc.stdout)[1] == 0


def _copy_vectors(tmp_path: Path) -> Path:
    out = tmp_path / "vectors"
    shutil.copytree(VECTORS, out)
    return out


def test_a_corrupted_vector_fails_and_names_the_case(built: Path, tmp_path: Path) -> None:
    vectors = _copy_vectors(tmp_path)
    path = vectors / "frames.json"
    doc = json.loads(path.read_text())
    case = next(c for c in doc["cases"] if c["kind"] == "short-beacon")
    chips = case["expect"]["chips"]
    case["expect"]["chips"] = chips[:-1] + ("0" if chips[-1] == "1" else "1")  # flip the last CRC chip
    path.write_text(json.dumps(doc))
    proc = _run(built, str(vectors))
    passed, failed = _counts(proc.stdout)
    assert proc.returncode != 0
    assert failed == 1 and passed == _case_count() - 1, proc.stdout
    assert case["name"] in proc.stdout


def test_a_corrupted_console_reply_fails(built: Path, tmp_path: Path) -> None:
    vectors = _copy_vectors(tmp_path)
    path = vectors / "console.json"
    doc = json.loads(path.read_text())
    case = doc["cases"][0]
    case["expect"]["steps"][0]["expect"][0] += " "
    path.write_text(json.dumps(doc))
    proc = _run(built, str(vectors))
    assert proc.returncode != 0
    assert _counts(proc.stdout)[1] == 1
    assert case["name"] in proc.stdout


def test_an_unknown_kind_fails(built: Path, tmp_path: Path) -> None:
    vectors = _copy_vectors(tmp_path)
    path = vectors / "crc.json"
    doc = json.loads(path.read_text())
    doc["cases"].append({"name": "mystery-case", "kind": "mystery", "input": {}, "expect": {}})
    path.write_text(json.dumps(doc))
    proc = _run(built, str(vectors))
    assert proc.returncode != 0
    assert "mystery-case" in proc.stdout and "unknown kind" in proc.stdout


def test_an_empty_vector_directory_fails(built: Path, tmp_path: Path) -> None:
    proc = _run(built, str(tmp_path))
    assert proc.returncode != 0


def test_property_tests_pass(built: Path) -> None:
    assert TEST_PROPERTIES.is_file()
    proc = _run(TEST_PROPERTIES)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert _counts(proc.stdout)[1] == 0


def _sanitizer_build(tmp_path: Path, test: str) -> Path:
    src = FIRMWARE / "arclight_luminaire" / "src"
    out = tmp_path / f"{test}_asan"
    cmd = ["g++", "-std=c++17", "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
           "-Wall", "-Wextra", "-Werror", f"-I{src}", str(FIRMWARE / "tests" / f"{test}.cpp"),
           *sorted(str(p) for p in (src / "protocol").glob("*.cpp")), "-o", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0 and "sanitize" in proc.stderr and "unrecognized" in proc.stderr:
        pytest.skip("g++ without -fsanitize=address,undefined")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.parametrize("test", ["test_vectors", "test_properties"])
def test_under_address_and_undefined_sanitizers(test: str, tmp_path: Path) -> None:
    program = _sanitizer_build(tmp_path, test)
    proc = _run(program, str(VECTORS))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert _counts(proc.stdout)[1] == 0
