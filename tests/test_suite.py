"""The test run itself: it builds outside the checkout, a stalled test fails with its name, and large
bytes are compared by digest with the first differing member named."""

import io
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from bitwise import assert_same_bytes
from quadfmi.paths import BUILD_DIR_VARIABLE, PROJECT_DIR, build_dir


def test_the_run_builds_outside_the_checkout(artefacts):
    """Every default build of the run (``quadfmi run``'s, the step loop's) goes to the run's own
    folder: a ``quadfmi run`` in the same checkout while the suite runs cannot rebuild under it."""
    assert os.environ[BUILD_DIR_VARIABLE]
    assert not build_dir().is_relative_to(PROJECT_DIR)
    assert all(path.is_relative_to(build_dir()) for path in artefacts.values())


def test_a_stalled_test_fails_with_its_name(request, tmp_path):
    """The run's per-test timeout (pytest-timeout, set in pyproject.toml) ends a test that hangs and
    names it; a test within its time passes."""
    assert 0 < float(request.config.getini("timeout")) <= 600
    (tmp_path / "test_stall.py").write_text("import time\n\ndef test_hangs():\n    time.sleep(60)\n\n"
                                            "def test_quick():\n    pass\n")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-c", str(PROJECT_DIR / "pyproject.toml"),
                           "--rootdir", str(tmp_path), "-p", "no:cacheprovider", "-n", "0", "-o", "timeout=2",
                           str(tmp_path / "test_stall.py")], capture_output=True, text=True, timeout=50)
    assert proc.returncode == 1, proc.stdout[-2000:]
    assert "FAILED" in proc.stdout and "test_hangs" in proc.stdout and "Timeout" in proc.stdout
    assert "1 failed, 1 passed" in proc.stdout


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for name, data in members.items():
            zf.writestr(zipfile.ZipInfo(name, (2020, 1, 1, 0, 0, 0)), data)
    return buffer.getvalue()


def test_archives_are_compared_by_digest_naming_the_member():
    """Two 2 MB archives that differ in one member: a short message naming that member, at once
    (pytest's own diff of the two byte strings would take minutes); equal ones pass."""
    big = os.urandom(2_000_000)
    first = _zip({"SystemStructure.ssd": b"<ssd/>", "resources/QuadPlant.fmu": big})
    second = _zip({"SystemStructure.ssd": b"<ssd/>", "resources/QuadPlant.fmu": big[:-1] + b"\0"})
    assert_same_bytes(first, _zip({"SystemStructure.ssd": b"<ssd/>", "resources/QuadPlant.fmu": big}))
    with pytest.raises(AssertionError) as failure:
        assert_same_bytes(first, second, "arrowhead.ssp")
    message = str(failure.value)
    assert message.startswith("arrowhead.ssp: sha256 ") and "member resources/QuadPlant.fmu" in message
    assert f"byte {len(big) - 1}" in message and len(message) < 300


def test_the_long_modules_go_out_first(request):
    """Each module conftest.LONG_FIRST names is one of the suite's (a renamed one would silently
    fall back to file order), and the run hands them out in that order, before the others."""
    from conftest import LONG_FIRST

    tests = Path(__file__).parent
    assert all((tests / name).is_file() for name in LONG_FIRST), [n for n in LONG_FIRST if not (tests / n).is_file()]
    assert request.config.getoption("loadscopereorder") is False
    order = list(dict.fromkeys(item.path.name for item in request.session.items))
    if set(LONG_FIRST) <= set(order):               # the whole suite collected
        assert order[:len(LONG_FIRST)] == list(LONG_FIRST)
