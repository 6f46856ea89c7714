import gc
import getpass
import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest

from cosim.fmu_build import TEST_MODELS, ensure_built, model_identifiers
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


@pytest.hookimpl(trylast=True)  # after pytest's own sessionfinish (tmp_path retention)
def pytest_sessionfinish(session, exitstatus):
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
    N/m spring of DESIGN.md) instead of the equal tuning's (tuned on the physical cable, some twenty
    times stiffer): for the control laws' own claims on the linear spring."""
    from cosim.wirestripper.tuning import hand_defaults

    return {f"{component}.{name}": value for name, value in hand_defaults(controller).items()}


def fmu(identifier: str, fmi_version: int = 2) -> str:
    """One FMU by model identifier, a plant model of models_src/ or a test model of tests/models/
    (built on demand), for test modules that need only their own; FMI 2.0, or 3.0 with fmi_version=3."""
    if identifier in model_identifiers(TEST_MODELS):
        return str(ensure_built([identifier], source_dir=TEST_MODELS, fmi_version=fmi_version)[0])
    return str(ensure_built([identifier], fmi_version=fmi_version)[0])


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
