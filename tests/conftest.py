import gc
import getpass
import json
import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import pytest

from cosim.fmu_build import MODELS_SRC, TEST_MODELS, ensure_built, model_identifiers
from fmu_instance import FMUInstance

# ---- a private temporary directory for the session, and the check that tests leave it empty -------
#
# At configuration (before any test, fixture or tmp_path) the session gets a fresh directory of its
# own as TMPDIR, for this process (tempfile.tempdir) and every subprocess it starts (the environment).
# At the end the session fails when anything is left in it but what is listed below; a clean
# session removes the directory, a failed one keeps it for inspection and says where it is.


def _pytest_base_names() -> set[str]:
    """pytest's own base for tmp_path: ``pytest-of-<user>`` (``pytest-of-unknown`` when the user
    name is unusable), see _pytest/tmpdir.py, TempPathFactory.getbasetemp. pytest keeps the last
    sessions' tmp_path folders in it by design (tmp_path_retention_count)."""
    try:
        user = getpass.getuser()
    except (ImportError, OSError, KeyError):
        user = "unknown"
    return {f"pytest-of-{user}", "pytest-of-unknown"}


def _dask_workspace_is_empty(path: Path) -> bool:
    """``dask-scratch-space``: distributed's WorkSpace (distributed/core.py Server.__init__ puts it at
    ``tempfile.gettempdir()/dask-scratch-space``; distributed/diskutils.py). Every scheduler, nanny and
    worker takes a ``worker-*``/``scheduler-*`` folder in it and removes that folder (and its ``.dirlock``)
    when it closes; the base folder and its two empty lock files, ``global.lock`` and ``purge.lock``,
    stay by design for the next workspace (which also purges folders of crashed processes). Harmless
    only in that state: a folder of a cluster still running or leaked is a leftover."""
    return path.is_dir() and {p.name for p in path.iterdir()} <= {"global.lock", "purge.lock"}


def _allowed(path: Path) -> bool:
    """What may stay in the session's temporary directory: by exact name, each with its reason."""
    if path.name in _pytest_base_names():
        return path.is_dir()
    if path.name == "dask-scratch-space":
        return _dask_workspace_is_empty(path)
    return False


def _leftovers(tmpdir: Path) -> list[str]:
    return sorted(p.name + ("/" if p.is_dir() else "") for p in tmpdir.iterdir() if not _allowed(p))


def pytest_configure(config):
    if hasattr(config, "workerinput"):  # a pytest-xdist worker: the controller's TMPDIR is inherited
        return
    session_tmp = tempfile.mkdtemp(prefix="cosim_tests_")
    config._cosim_saved_tmp = (os.environ.get("TMPDIR"), tempfile.tempdir)
    config._cosim_session_tmp = Path(session_tmp)
    os.environ["TMPDIR"] = session_tmp
    tempfile.tempdir = session_tmp


def pytest_collection_modifyitems(session, config, items):
    """The monolithic references start computing on the second core once their tests are collected,
    and their tests run last: the other tests run meanwhile."""
    import references

    needing = [item for item in items if item.path.name == "test_convergence.py"]
    if needing and hasattr(config, "_cosim_session_tmp"):
        references.BACKGROUND.append(references.Background(config._cosim_session_tmp / "references"))
        items[:] = [item for item in items if item.path.name != "test_convergence.py"] + needing


@pytest.hookimpl(trylast=True)  # after pytest's own sessionfinish (tmp_path retention)
def pytest_sessionfinish(session, exitstatus):
    import references

    while references.BACKGROUND:  # killed if the session ends before it is done; its folder removed
        references.BACKGROUND.pop().stop()
    config = session.config
    tmpdir = getattr(config, "_cosim_session_tmp", None)
    if tmpdir is None:
        return
    gc.collect()  # objects that clean up when freed (an execution that extracted an FMU, say)
    leftovers = _leftovers(tmpdir)
    if leftovers:
        if session.exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
            session.exitstatus = pytest.ExitCode.TESTS_FAILED  # what pytest exits with
        config._cosim_tmp_report = (
            f"the tests left {len(leftovers)} item(s) in the session's temporary directory {tmpdir}: "
            + ", ".join(leftovers) + f" (the session fails: exit status {int(session.exitstatus)})")
        if config.pluginmanager.get_plugin("terminalreporter") is None:
            print(config._cosim_tmp_report)
    elif session.exitstatus == pytest.ExitCode.OK or not any(tmpdir.iterdir()):
        shutil.rmtree(tmpdir, ignore_errors=True)
    else:  # tests failed: keep their tmp_path folders
        config._cosim_tmp_report = f"the tmp_path folders of this session are under {tmpdir}"


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """Called by the terminal reporter after pytest_sessionfinish: the leftovers, next to the totals."""
    report = getattr(config, "_cosim_tmp_report", None)
    if report is None:
        return
    if report.startswith("the tests left"):
        terminalreporter.write_sep("=", "leftovers in the temporary directory", red=True, bold=True)
        terminalreporter.write_line(report, red=True)
    else:
        terminalreporter.write_line(report)


def pytest_unconfigure(config):
    saved = getattr(config, "_cosim_saved_tmp", None)
    if saved is None:
        return
    tmpdir = config._cosim_session_tmp
    if tmpdir.is_dir() and not any(tmpdir.iterdir()):  # no session ran (--help, --version): nothing to keep
        tmpdir.rmdir()
    environ_tmpdir, tempfile.tempdir = saved
    if environ_tmpdir is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = environ_tmpdir


# ---- the FMUs -----------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def plant_fmus():
    """The three plant FMUs, built from models_src/ when their sources changed:
    {"CablePlant": path, "GearTrain": path, "ServoMotor": path}."""
    identifiers = model_identifiers()
    return {identifier: str(path) for identifier, path in zip(identifiers, ensure_built(identifiers))}


@pytest.fixture(scope="session")
def test_fmus():
    """The domain-neutral test FMUs of tests/models/ (a mass, a spring-damper, a unilateral spring),
    built into build/test_fmus/ when their sources changed: {"Mass": path, ...}; FMI 2.0, so without
    the FMI 3.0-only Fmi3Types."""
    identifiers = model_identifiers(TEST_MODELS, fmi_version=2)
    return {identifier: str(path)
            for identifier, path in zip(identifiers, ensure_built(identifiers, source_dir=TEST_MODELS))}


@pytest.fixture(scope="session")
def fmi3_fmus():
    """The FMI 3.0 builds of the plant (fmus/fmi3/) and of the test models TypesFeedthrough and the
    FMI 3.0-only Fmi3Types (build/test_fmus/fmi3/), built when their sources changed: {identifier: path}."""
    plant = model_identifiers(fmi_version=3)
    paths = dict(zip(plant, ensure_built(plant, fmi_version=3)))
    tests = ["Fmi3Types", "TypesFeedthrough"]
    paths.update(zip(tests, ensure_built(tests, source_dir=TEST_MODELS, fmi_version=3)))
    return {identifier: str(path) for identifier, path in paths.items()}


def on_linear_spring(scenario_text: str) -> str:
    """A wire-stripper scenario with its CablePlant replaced by the UnilateralSpring test model (the
    spring the force-control laws assume, surface at the cable's gap): for the control laws' own claims."""
    spring = fmu("UnilateralSpring")
    text, count = re.subn(r'fmu = "CablePlant"\n(parameters = [^\n]*\n)?', f'fmu = "{spring}"\n', scenario_text)
    assert count == 1, "the scenario has no CablePlant component"
    return text


def hand_set(controller: str, component: str = "controller") -> dict:
    """Overrides that give `controller` its hand-set gains (its source's defaults, designed on the 5e4
    N/m spring of docs/design.md) instead of the equal tuning's (tuned on the physical cable, some twenty
    times stiffer): for the control laws' own claims on the linear spring."""
    from cosim.wirestripper.tuning import hand_defaults

    return {f"{component}.{name}": value for name, value in hand_defaults(controller).items()}


_FMUS: dict[tuple[str, int], str] = {}  # (identifier, FMI version) -> path, once built in this session


def fmu(identifier: str, fmi_version: int = 2) -> str:
    """One FMU by model identifier, a plant model of models_src/ or a test model of tests/models/
    (built on demand), for test modules that need only their own; FMI 2.0, or 3.0 with fmi_version=3.
    Checked against its sources once per session (tests change no model source in place)."""
    key = (identifier, fmi_version)
    if key not in _FMUS:
        source_dir = TEST_MODELS if identifier in model_identifiers(TEST_MODELS) else MODELS_SRC
        _FMUS[key] = str(ensure_built([identifier], source_dir=source_dir, fmi_version=fmi_version)[0])
    return _FMUS[key]


@pytest.fixture
def reused_builds(monkeypatch):
    """ensure_built without the compiler, for tests of what it decides (which FMUs, which versions, the
    messages, the hash records): build_fmu copies this session's build of the same model (identifier and
    FMI version, from the same sources) into the output directory. Yields the list of build_fmu calls,
    each (model folder, output directory, FMI version). The compiling itself is tested where the
    session's FMUs are built and by a set of one's own in tests/test_build.py."""
    from cosim import fmu_build

    calls: list[tuple[Path, Path, int]] = []
    compile_fmu = fmu_build.build_fmu
    session_dirs = {fmu_build.default_out_dir(source_dir, version)
                    for source_dir in (MODELS_SRC, TEST_MODELS) for version in (2, 3)}

    def build_fmu(folder: Path, out_dir: Path, fmi_version: int = 2) -> Path:
        if Path(out_dir).resolve() in session_dirs:  # the session's own build, which the copy is made of
            return compile_fmu(folder, out_dir, fmi_version)
        calls.append((folder, out_dir, fmi_version))
        identifier = fmu_build.load_table(folder).identifier
        target = Path(out_dir) / f"{identifier}.fmu"
        shutil.copyfile(fmu(identifier, fmi_version), target)
        return target

    monkeypatch.setattr(fmu_build, "build_fmu", build_fmu)
    yield calls


@pytest.fixture
def fmu_instance():
    """Factory of :class:`fmu_instance.FMUInstance`: ``fmu_instance(identifier_or_path, **start_values)``
    instantiates a plant or test model by identifier, or any FMU by path, and initializes it with the
    start values (time 0). Options: ``initialize=False`` leaves it instantiated (no start values
    then), ``instance_name``, ``logging_on``. Every instance made is closed at teardown."""
    made: list[FMUInstance] = []

    def make(identifier_or_path: str | Path, *, initialize: bool = True, instance_name: str | None = None,
             logging_on: bool = False, **start_values) -> FMUInstance:
        text = str(identifier_or_path)
        path = text if text.endswith(".fmu") or os.sep in text else fmu(text)
        if start_values and not initialize:
            raise TypeError("start values are set by initializing: not with initialize=False")
        instance = FMUInstance(path, instance_name=instance_name, logging_on=logging_on)
        made.append(instance)
        if initialize:
            instance.initialize(start_values)
        return instance

    yield make
    errors = []
    for instance in reversed(made):
        try:
            instance.close()
        except Exception as exc:  # close the others all the same
            errors.append(f"{instance!r}: {exc}")
    assert not errors, errors


# ---- model folders and FMU sources of a test's own ----------------------------------------------


def write_table(folder: Path, rows: list[dict], **model) -> Path:
    """A model folder `folder` with a variables.toml of the variable rows `rows` (each a dict of the
    row's keys), its [model] identifier "T", description "t" and the further keys `model` (e.g.
    fmi=[3]), for tests of the table's syntax: returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    header = {"identifier": "T", "description": "t", **model}
    text = ["[model]\n" + "".join(f"{key} = {json.dumps(value)}\n" for key, value in header.items())]
    for row in rows:
        text.append("[[variable]]\n" + "".join(f"{key} = {json.dumps(value)}\n" for key, value in row.items()))
    (folder / "variables.toml").write_text("\n".join(text))
    return folder


def run_sanitized(fmu_path: str | Path, source_files: list[str], driver_text: str, tmp_path: Path) -> None:
    """The C sources `source_files` an FMU carries (its sources/), compiled with `driver_text` as
    driver.c under -fsanitize=address,undefined and run: the driver must exit 0 and print "done" last,
    with no leak, use after free, overflow (LeakSanitizer runs at exit) or undefined behaviour. The
    test is skipped where there is no C compiler or it has no sanitizers."""
    import fmpy

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    with zipfile.ZipFile(fmu_path) as archive:
        archive.extractall(tmp_path)
    sources = tmp_path / "sources"
    (sources / "driver.c").write_text(driver_text)
    includes = Path(fmpy.__file__).parent / "c-code"
    files = [str(sources / name) for name in source_files] + [str(sources / "driver.c")]
    exe = tmp_path / "driver"
    build = subprocess.run([compiler, "-std=c99", "-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                            f"-I{sources}", f"-I{includes}", *files, "-lm", "-o", str(exe)],
                           capture_output=True, text=True, timeout=300)
    if build.returncode != 0 and "sanitize" in build.stderr:
        pytest.skip(f"the compiler has no sanitizers: {build.stderr[-300:]}")
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120,
                         env={"ASAN_OPTIONS": "detect_leaks=1", "UBSAN_OPTIONS": "halt_on_error=1"})
    assert run.returncode == 0 and run.stdout.splitlines()[-1] == "done", run.stdout[-2000:] + run.stderr[-4000:]
    assert "runtime error" not in run.stderr, run.stderr[-4000:]
