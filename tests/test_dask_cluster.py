"""Sweeps on a real Dask cluster whose workers share no files with the client: a `dask scheduler` and
two `dask worker` processes on localhost, each worker in a mount namespace of its own in which the
project checkout and the temporary directory (where the client's scenario, CSV profile and sweep
folders are) are empty filesystems, with cosim installed from a wheel into the workers' own folder —
what a worker on another machine has. Results must equal the serial executor's, also after a worker
is killed in the middle of the sweep."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

import cosim
import cosim.sweep as sweep_module

ROOT = Path(__file__).resolve().parent.parent
DASK = Path(sys.executable).parent / "dask"
# run inside the worker's new mount namespace: keep the Python environment (bound aside, then back at
# its own path), hide the temporary directory, the checkout and the user's cache folder under empty
# tmpfs, then become the worker
HIDE = r"""
set -e
keep="$1"; aside="$2"; shift 2
mount --bind "$keep" "$aside"
for hidden in "$TMP_DIR" "$CHECKOUT" "$USER_CACHE"; do
    if [ -d "$hidden" ]; then mount -t tmpfs tmpfs "$hidden"; fi
done
mkdir -p "$keep"
mount --move "$aside" "$keep"
exec "$@"
"""
SWEEP_TIMEOUT_S = 240


def _stop(processes) -> None:
    for proc in processes:
        if proc.poll() is None:
            proc.terminate()
    for proc in processes:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Cluster:
    """A scheduler and hidden workers, started and stopped by the fixture."""

    def __init__(self, stage: Path):
        self.stage = stage
        self.scheduler = None
        self.workers: list[subprocess.Popen] = []
        self.address = ""

    def start(self, n_workers: int = 2) -> None:
        # what a worker needs: cosim installed (not the checkout) and its dependencies
        site = self.stage / "site"
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(ROOT)],
                       check=True, capture_output=True, timeout=300, cwd=self.stage)
        scheduler_file = self.stage / "scheduler.json"
        # a run lost with its worker is KilledWorker at once (Dask's default reschedules it up to 3 times):
        # cosim's own resubmission is what the kill test then checks
        self.scheduler = subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                           "--no-dashboard", "--scheduler-file", str(scheduler_file)],
                                          cwd=self.stage, stdout=subprocess.DEVNULL,
                                          stderr=open(self.stage / "scheduler.log", "wb"),
                                          env={**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"})
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            assert self.scheduler.poll() is None, (self.stage / "scheduler.log").read_text()
            time.sleep(0.05)
        self.address = json.loads(scheduler_file.read_text())["address"]
        for _ in range(n_workers):
            self.add_worker()

    def add_worker(self) -> subprocess.Popen:
        k = len(self.workers)
        work = self.stage / f"worker-{k}"
        (work / "home").mkdir(parents=True)
        environment = sys.prefix if Path(sys.prefix).is_relative_to(ROOT) or \
            Path(sys.prefix).is_relative_to(tempfile.gettempdir()) else str(self.stage / "no-environment")
        (self.stage / f"aside-{k}").mkdir()
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "PYTHONPATH": str(self.stage / "site"),
               "HOME": str(work / "home"), "TMP_DIR": tempfile.gettempdir(), "CHECKOUT": str(ROOT),
               "USER_CACHE": str(Path.home() / ".cache"), "PYTHONDONTWRITEBYTECODE": "1"}
        worker = subprocess.Popen(
            ["unshare", "--mount", "--propagation", "private", "sh", "-c", HIDE, "hide", environment,
             str(self.stage / f"aside-{k}"), str(DASK), "worker", self.address, "--nthreads", "1", "--no-nanny",
             "--no-dashboard", "--name", f"hidden-{k}", "--local-directory", str(work / "dask")],
            cwd=work, env=env, stdout=subprocess.DEVNULL, stderr=open(self.stage / f"worker-{k}.log", "wb"))
        self.workers.append(worker)
        return worker

    def log(self) -> str:
        return "\n".join(f"--- {path.name}\n{path.read_text(errors='replace')[-3000:]}"
                         for path in sorted(self.stage.glob("*.log")))

    def stop(self) -> None:
        _stop(self.workers + ([self.scheduler] if self.scheduler else []))


@pytest.fixture(scope="module")
def cluster():
    if shutil.which("unshare") is None:
        pytest.fail("the cluster test needs util-linux's unshare (Debian: util-linux)")
    # the workers' folders: outside the temporary directory and the checkout, which they do not see
    stage = Path(tempfile.mkdtemp(prefix="cosim-cluster-", dir="/var/tmp"))
    cluster = Cluster(stage)
    try:
        cluster.start()
        from distributed import Client

        with Client(cluster.address, timeout=60) as client:
            try:
                client.wait_for_workers(2, timeout=90)
            except Exception:
                pytest.fail(f"the workers did not join the scheduler:\n{cluster.log()}")
        yield cluster
    finally:
        cluster.stop()
        shutil.rmtree(stage, ignore_errors=True)


@pytest.fixture
def client(cluster):
    from distributed import Client

    with Client(cluster.address, timeout=60) as client:
        yield client


SCENARIO = ROOT / "scenarios" / "constant_force_stiffness_jump.toml"


def client_files(tmp_path: Path) -> Path:
    """A scenario in the client's temporary folder: FMUs by name and one by a relative path, the
    reference force from a CSV file beside it, a sweep spec over it."""
    (tmp_path / "fmus").mkdir()
    shutil.copy(ROOT / "fmus" / "CablePlant.fmu", tmp_path / "fmus" / "Cable.fmu")
    (tmp_path / "force.csv").write_text("time,force\n0.0,0.0\n0.3,15.0\n1.0,25.0\n")
    text = SCENARIO.read_text()
    text = text.replace('fmu = "CablePlant"', 'fmu = "fmus/Cable.fmu"')
    head, _, tail = text.partition("[reference]")
    text = head + textwrap.dedent("""\
        [reference]
        target = "controller.f_ref"
        kind = "csv"
        file = "force.csv"
        time_column = "time"
        value_column = "force"
        """) + tail[tail.index("[[events]]"):]
    (tmp_path / "scenario.toml").write_text(text)
    spec = tmp_path / "spec.toml"
    spec.write_text(textwrap.dedent("""\
        scenario = "scenario.toml"
        [design]
        kind = "grid"
        replicates = 2
        seed_parameter = "cable.seed"
        [parameters]
        "cable.insulation_thickness" = { values = [3.0e-3, 3.3e-3] }
        [overrides]
        "simulation.stop" = 2.5
        "cable.unevenness_amplitude" = 0.3
        """))
    return spec


def same_runs(result, reference) -> None:
    volatile = ["wall_time_s", "worker"]
    summary, expected = result.summary, reference.summary
    assert len(summary) == len(expected) and summary.run_id.is_unique  # each run once
    assert (expected.status == "ok").all(), expected.error.tolist()
    assert summary.drop(columns=volatile).equals(expected.drop(columns=volatile))
    for run_id in expected.run_id:
        assert result.frame(run_id).equals(reference.frame(run_id)), run_id  # bit-identical


def test_a_worker_keeps_files_by_hash_and_refuses_wrong_bytes_or_another_version(tmp_path):
    import hashlib

    from cosim.sweep.bundle import FileCache
    from cosim.sweep.worker import execute_shipped

    cache = FileCache(tmp_path / "cache")
    fmu = (ROOT / "fmus" / "GearTrain.fmu").read_bytes()
    sha = hashlib.sha256(fmu).hexdigest()
    folder = cache.local(sha, "GearTrain.fmu", fmu)
    assert folder == tmp_path / "cache" / sha and (folder / "modelDescription.xml").is_file()
    assert cache.local(sha, "GearTrain.fmu", None) == folder  # kept: not sent again, not extracted again
    assert cosim.descriptions.read_fmu(folder).name == "GearTrain"  # an extracted FMU is read in place
    with pytest.raises(ValueError, match="do not have the sha256"):
        cache.local(hashlib.sha256(b"other").hexdigest(), "profile.csv", b"tampered")
    with pytest.raises(FileNotFoundError, match="not in this worker's cache"):
        cache.local(hashlib.sha256(b"other").hexdigest(), "profile.csv", None)
    import io
    import zipfile

    for entry in ("../outside.txt", "/outside.txt"):  # entries that would land outside the cache: never there
        evil = io.BytesIO()
        with zipfile.ZipFile(evil, "w") as archive:
            archive.writestr("modelDescription.xml", "<fmiModelDescription/>")
            archive.writestr(entry, "escaped")
        evil = evil.getvalue()
        try:
            cache.local(hashlib.sha256(evil).hexdigest(), "Evil.fmu", evil)
        except Exception as exc:  # fmpy's extraction refuses an absolute entry
            assert entry.startswith("/") and "Illegal path" in str(exc)
        assert not (tmp_path / "outside.txt").exists() and not Path("/outside.txt").exists()
    csv = b"time,force\n0,1\n"  # the same bytes under two names: each name kept
    first = cache.local(hashlib.sha256(csv).hexdigest(), "force.csv", csv)
    second = cache.local(hashlib.sha256(csv).hexdigest(), "ramp.csv", csv)
    assert first.read_bytes() == second.read_bytes() == csv and first.parent == second.parent
    task = {"run_id": "r", "index": 0, "point": 0, "replicate": 0, "seed": 1, "parameters": {}, "files": {},
            "cosim_version": "0.0.0-other", "scenario": None, "overrides": {}}
    row = execute_shipped(task, {})["row"]
    assert row["status"] == "error" and f"cosim {cosim.__version__}, the client 0.0.0-other" in row["error"]
    row = execute_shipped({**task, "cosim_version": cosim.__version__, "cosim_code": "0" * 64}, {})["row"]
    assert row["status"] == "error" and "their installed files differ" in row["error"]


def test_a_scheduler_without_workers_is_a_message_not_a_wait_for_good(tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                  "--scheduler-file", str(scheduler_file)], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        address = json.loads(scheduler_file.read_text())["address"]
        spec = client_files(tmp_path)
        done = subprocess.run([sys.executable, "-m", "cosim.sweep", str(spec), "--dask", address, "-o",
                               str(tmp_path / "out"), "-q"], capture_output=True, text=True, timeout=120,
                              env={**os.environ, "COSIM_DASK_WORKER_WAIT_S": "2"})
    finally:
        _stop([scheduler])
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert f"no Dask worker joined the scheduler at {address} within 2 s" in done.stderr


def test_the_workers_see_neither_the_checkout_nor_the_client_files(client, tmp_path):
    marker = tmp_path / "client_file.txt"
    marker.write_text("the client's")
    for path, visible in [(ROOT / "cosim" / "__init__.py", False), (ROOT / "fmus", False), (marker, False),
                          (Path(sys.executable), True)]:
        seen = client.run(os.path.exists, str(path))
        assert len(seen) == 2 and set(seen.values()) == {visible}, (path, seen)
    where = client.run(eval, "__import__('cosim').__file__")
    assert all(not Path(p).is_relative_to(ROOT) for p in where.values()), where  # the installed copy


def test_a_sweep_on_hidden_workers_equals_the_serial_sweep(cluster, tmp_path):
    spec = sweep_module.load_spec(client_files(tmp_path))
    serial = cosim.sweep(spec, "serial", folder=tmp_path / "serial", progress=False)
    assert serial.summary.frame_file.ne("").all()
    # from the command line, as a user points a sweep at a cluster
    done = subprocess.run([sys.executable, "-m", "cosim.sweep", str(tmp_path / "spec.toml"), "--dask", cluster.address,
                           "-o", str(tmp_path / "dask"), "-q"], capture_output=True, text=True,
                          timeout=SWEEP_TIMEOUT_S, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr + cluster.log()
    on_cluster = cosim.read(tmp_path / "dask")
    same_runs(on_cluster, serial)
    assert on_cluster.summary.worker.nunique() == 2  # both workers ran some
    # each worker keeps each file once by its hash (in its own local directory), an FMU extracted there
    import hashlib

    expected = sorted(hashlib.sha256(p.read_bytes()).hexdigest() for p in
                      [ROOT / "fmus" / "ServoMotor.fmu", ROOT / "fmus" / "GearTrain.fmu",
                       tmp_path / "fmus" / "Cable.fmu", tmp_path / "force.csv"])
    caches = [cache for k in range(len(cluster.workers)) if cluster.workers[k].poll() is None
              for cache in (cluster.stage / f"worker-{k}" / "dask").rglob("cosim-files")]
    assert len(caches) == 2
    kept = {}
    for cache in caches:
        assert sorted(p.name for p in cache.iterdir()) == expected
        assert len(list(cache.glob("*/modelDescription.xml"))) == 3
        kept.update({path: path.stat().st_ino for path in cache.rglob("*")})
    # a second sweep on the same workers neither receives nor extracts them again
    again = subprocess.run([sys.executable, "-m", "cosim.sweep", str(tmp_path / "spec.toml"), "--dask", cluster.address,
                            "-o", str(tmp_path / "again"), "-q"], capture_output=True, text=True,
                           timeout=SWEEP_TIMEOUT_S, cwd=tmp_path)
    assert again.returncode == 0, again.stdout + again.stderr
    assert {path: path.stat().st_ino for cache in caches for path in cache.rglob("*")} == kept


def test_an_ssp_archive_sweep_on_hidden_workers_equals_the_serial_sweep(cluster, client, test_fmus, tmp_path):
    """A scenario that references an SSP archive: its FMUs come out of the client's archive cache (which the
    workers do not see either) and travel by content like any other."""
    from cosim.ssp import export_ssp

    scenario = (ROOT / "tests" / "models" / "oscillator.toml").read_text()
    for name, path in test_fmus.items():
        scenario = scenario.replace(f"../../build/test_fmus/{name}.fmu", path)
    (tmp_path / "oscillator.toml").write_text(scenario)
    export_ssp(cosim.load(tmp_path / "oscillator.toml"), tmp_path / "oscillator.ssp")
    (tmp_path / "with_archive.toml").write_text('ssp = "oscillator.ssp"\n[simulation]\nstop = 0.5\n')
    (tmp_path / "spec.toml").write_text(textwrap.dedent("""\
        scenario = "with_archive.toml"
        [parameters]
        "mass.x0" = { values = [0.05, 0.1, 0.2] }
        "spring.d" = { values = [0.5, 1.0] }
        """))
    spec = sweep_module.load_spec(tmp_path / "spec.toml")
    serial = cosim.sweep(spec, "serial", folder=tmp_path / "serial", progress=False)
    on_cluster = cosim.sweep(spec, "dask", address=client, folder=tmp_path / "dask", progress=False)
    same_runs(on_cluster, serial)
    assert serial.summary["mass.x:max"].nunique() == 3  # the swept values reached the FMUs


def test_killing_a_worker_mid_sweep_loses_no_run(cluster, client, tmp_path):
    spec = sweep_module.load_spec(client_files(tmp_path))
    serial = cosim.sweep(spec, "serial", folder=tmp_path / "serial", progress=False)
    pids = client.run(os.getpid)
    killed = {}

    def kill_a_busy_worker(done, total, row):  # at the first finished run: runs are in flight on both
        if not killed:
            busy = {address: keys for address, keys in client.processing().items() if keys}
            address = next(iter(busy))
            killed.update(address=address, pid=pids[address], in_flight=len(busy[address]))
            os.kill(pids[address], signal.SIGKILL)

    try:
        on_cluster = cosim.sweep(spec, "dask", address=client, folder=tmp_path / "dask", progress=kill_a_busy_worker)
    finally:
        if killed:  # the cluster gets its second worker back, for the tests after this one
            cluster.add_worker()
            client.wait_for_workers(2, timeout=90)
    assert killed["in_flight"] >= 1  # a run was lost with the worker (KilledWorker: see Cluster.start) ...
    same_runs(on_cluster, serial)  # ... and done elsewhere: every run once, as the serial sweep has it
    workers = on_cluster.summary.worker.str.rsplit(":", n=1).str[1].astype(int)
    assert set(workers) <= set(pids.values())
    assert (workers != killed["pid"]).sum() >= len(workers) - 1  # the killed worker finished one run at most
