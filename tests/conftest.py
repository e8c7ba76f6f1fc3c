"""Shared fixtures: the FMUs and SSP archives are built once per test run by `quadfmi build`, into a
build folder of the run's own (never the checkout's ``build/``), shared by every pytest-xdist
worker under a lock.

The run has a temporary folder of its own (``TMPDIR``, inherited by the workers and by every
subprocess) that must be empty at the end but for the build folder and pytest's ``tmp_path``
folders: whoever extracts an FMU or stages a file there must remove it. ``QUADFMI_BUILD_DIR``
points every default build of the package (``quadfmi run``, ``quadfmi build``, the step loop) at the
run's build folder; ``QUADFMI_TEST_BUILD_DIR`` names a folder to build into instead (kept, and
so reused by the next run: for a developer's repeated runs, not for CI).
"""

import os

# One BLAS thread per process, set before NumPy loads OpenBLAS (here and, inherited, in the xdist
# workers and every subprocess): the run already has a process per core, and OpenBLAS's own
# threads on top made each small matrix call wait for the others (scipy's expm of a 24 x 24
# matrix took 1.1 ms with them at load 7, 0.14 ms without; the stability analysis is hundreds).
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import shutil  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from quadfmi.build import build  # noqa: E402
from quadfmi.fmu.build_cache import stamp_path  # noqa: E402
from quadfmi.fmu.native_build import locked  # noqa: E402
from quadfmi.paths import BUILD_DIR_VARIABLE  # noqa: E402

#: a build folder to keep between runs instead of the run's own
_KEPT_BUILD_VARIABLE = "QUADFMI_TEST_BUILD_DIR"


def _is_xdist_worker() -> bool:
    return "PYTEST_XDIST_WORKER" in os.environ


def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto``: three workers per two cores (2 on one core). Much of the suite waits (on a
    browser, wine, a Dask cluster, a signal test's sleeps, a build lock), and a worker beyond
    one per core fills that wait; a fourth on two cores only competed for them (the whole suite
    alternating on 2 cores, quiet: 3 workers 280 and 305 s, 518 and 567 CPU-s; 4 workers 297 and
    314 s, 550 and 580 CPU-s; 2 workers 288 s, 511 CPU-s). On a loaded machine the run keeps
    its share of the cores (three processes of five get 60 % of them)."""
    cores = os.cpu_count() or 1
    return cores + (cores + 1) // 2


#: the modules that take longest (CPU per module in a run of the suite: a second full build, the
#: sanitizer build, other FMI tools, Dask clusters, a browser), handed out first so that the run
#: does not end on one of them while the other workers have finished (it ended on the second
#: build's 68 s, started at 380 s, when the modules went out by their number of tests); the rest
#: follow in file order (``--no-loadscope-reorder``)
LONG_FIRST = ("test_build_reproducible.py", "test_interop.py", "test_fmi2_state_machine.py", "test_sweep.py",
              "test_codegen.py", "test_cli.py", "test_native_controllers.py", "test_container.py",
              "test_controller_fmus.py", "test_report.py", "test_win64.py", "test_steploop.py")


def pytest_collection_modifyitems(config, items):
    """The modules of :data:`LONG_FIRST` first, in that order, each module's tests in their order."""
    rank = {name: k for k, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_configure(config):
    """Point every temporary file of the run (and of its workers and subprocesses) at a fresh folder,
    and every default build at the run's build folder (made by the controlling process only)."""
    config.quadfmi_environment_before = {name: os.environ.get(name) for name in
                                         ("TMPDIR", BUILD_DIR_VARIABLE)}
    config.quadfmi_tempdir_before = tempfile.tempdir
    if not _is_xdist_worker():
        run_tmp = config.quadfmi_run_tmp = Path(tempfile.mkdtemp(prefix="quadfmi-test-session-"))
        os.environ[BUILD_DIR_VARIABLE] = os.environ.get(_KEPT_BUILD_VARIABLE) or str(run_tmp / "build")
        os.environ["TMPDIR"] = str(run_tmp)
    tempfile.tempdir = os.environ["TMPDIR"]


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    """In the controlling process: fail the run when it left anything in its temporary folder but its
    build folder and pytest's own ``tmp_path`` folders (``pytest-of-<user>``), then have it removed.
    Last of the session's end: pytest's own end then cleans its ``tmp_path`` links before the folder
    goes (run in one process, its cleanup met the removal half done: FileNotFoundError, 1 run in 12)."""
    config = session.config
    tempfile.tempdir = config.quadfmi_tempdir_before
    for name, value in config.quadfmi_environment_before.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
    if _is_xdist_worker():
        return
    run_tmp = config.quadfmi_run_tmp
    left = sorted(p.name for p in run_tmp.iterdir() if not p.name.startswith("pytest-of-") and p.name != "build")
    # removed by a process of its own that the run does not wait for: on a disk mounted with
    # online discard (as this machine's) deleting the run's tens of thousands of files (builds,
    # unpacked FMUs, results) took 10-20 s after the last test
    subprocess.Popen(["rm", "-rf", str(run_tmp)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, start_new_session=True)
    if left:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
        print(f"\nthe test session left {len(left)} entries in its temporary folder: {', '.join(left[:10])}")


@pytest.fixture
def default_signals():
    """SIGINT, SIGTERM and SIGHUP at Python's start-up dispositions and unblocked for the test, put
    back after: a suite started under ``nohup`` (SIGHUP ignored) or as a shell's background job
    (SIGINT ignored) hands its workers those, and a library of an earlier test may leave its own."""
    import signal

    from quadfmi.interrupts import INTERRUPTS

    defaults = {signum: signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL
                for signum in INTERRUPTS}
    previous = {signum: signal.signal(signum, handler) for signum, handler in defaults.items()}
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, set(defaults))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@pytest.fixture(scope="session")
def build_root() -> Path:
    """The run's build folder (``$QUADFMI_BUILD_DIR``), shared by every worker."""
    return Path(os.environ[BUILD_DIR_VARIABLE])


def _built(build_root: Path, name: str, make):
    """``make()``, run by one worker at a time (the others wait, then find the build up to date)."""
    build_root.mkdir(parents=True, exist_ok=True)
    with locked(build_root / f".test-{name}.lock"):
        return make()


@pytest.fixture(scope="session")
def artefacts(build_root) -> dict[str, Path]:
    """Built FMUs and SSP archives, by file name (``QuadPlant.fmu``, ``arrowhead.ssp``, ...)."""
    return _built(build_root, "build", lambda: build(build_root))


@pytest.fixture(scope="session")
def plant_fmu(artefacts) -> Path:
    return artefacts["QuadPlant.fmu"]


@pytest.fixture(scope="session")
def plant_fmu_only(build_root) -> Path:
    """``QuadPlant.fmu`` built by its own builder alone (does not need the other FMUs)."""
    from quadfmi.fmu.plant import build_plant_fmu

    return _built(build_root, "build", lambda: build_plant_fmu(build_root / "fmus"))


@pytest.fixture(scope="session")
def controller_fmus(build_root) -> dict[str, Path]:
    """The three controller FMUs (the default, native variant) built by their own builder alone,
    by file name."""
    from quadfmi.fmu.controllers import build_controller_fmus

    return _built(build_root, "build", lambda: {p.name: p for p in build_controller_fmus(build_root / "fmus")})


@pytest.fixture(scope="session")
def radio_fmus(build_root) -> dict[int, Path]:
    """``Radio.fmu`` built by its own builder alone, by FMI version (2, 3: one compile)."""
    from quadfmi.fmu.radio import build_radio_fmu

    return _built(build_root, "build", lambda: {
        2: build_radio_fmu(build_root / "fmus"),
        3: build_radio_fmu(build_root / "fmi3" / "fmus", fmi_version=3, work_dir=build_root)})


#: the FMUs that are the same in either controllers' variant
_VARIANT_FREE_FMUS = ("QuadPlant.fmu", "Radio.fmu")


def _seeded(folder: Path, artefacts: dict[str, Path]) -> Path:
    """``folder`` given the run's own build of the FMUs of either variant, with their build stamps:
    its build finds them up to date instead of compiling the plant and the radio again."""
    for name in _VARIANT_FREE_FMUS:
        built = artefacts[name]
        stamp = stamp_path(built)
        for source, target in ((built, folder / "fmus" / name), (stamp, folder / ".stamps" / stamp.name)):
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, target)
    return folder


@pytest.fixture(scope="session")
def python_artefacts(build_root, artefacts) -> dict[str, Path]:
    """``quadfmi build --controllers python --out <build>/python``: the FMUs with the pythonfmu
    controllers and the SSP archives made of them, by file name (the plant and the radio those of
    the run's build)."""
    return _built(build_root, "python", lambda: build(_seeded(build_root / "python", artefacts), controllers="python"))


@pytest.fixture(scope="session")
def python_controller_fmus(python_artefacts) -> dict[str, Path]:
    """The pythonfmu controller FMUs, by file name."""
    from quadfmi.fmu.controllers import controller_models

    return {f"{model}.fmu": python_artefacts[f"{model}.fmu"] for model in controller_models()}


@pytest.fixture(scope="session")
def arrowhead(artefacts) -> Path:
    """The paper's arrowhead system (section V), ``<build>/ssp/arrowhead.ssp``."""
    return artefacts["arrowhead.ssp"]
