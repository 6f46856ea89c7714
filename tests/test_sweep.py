"""Parameter sweeps: spec checks and designs, executor equivalence (serial, process pool, Dask
LocalCluster), resume after a real kill -9, failure isolation, the report, and the notebook run by a
real Jupyter kernel."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import cosim
import cosim.report
import cosim.sweep as sweep_module
from cosim.checks import ScenarioError

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "scenarios" / "default.toml"


def write_spec(tmp_path: Path, body: str, name: str = "spec.toml", scenario: Path = DEFAULT) -> Path:
    path = tmp_path / name
    path.write_text(f'scenario = "{scenario}"\n' + textwrap.dedent(body))
    return path


GRID = """
[design]
kind = "grid"
replicates = 2
seed = 1
seed_parameter = "cable.seed"

[parameters]
"cable.insulation_thickness" = { min = 2.6e-3, max = 3.4e-3, steps = 2 }

[overrides]
"simulation.stop" = 1.0
"cable.unevenness_amplitude" = 0.3   # the replicates' seeds visibly matter
"""


# ---- spec and designs ------------------------------------------------------------------------------


@pytest.mark.parametrize("body, key, expected", [
    ('[design]\nknd = "grid"\n[parameters]\n"cable.insulation_thickness" = { values = [3e-3] }\n',
     "design.knd", "did you mean 'kind'"),
    ('[design]\nkind = "grd"\n[parameters]\n"cable.insulation_thickness" = { values = [3e-3] }\n',
     "design.kind", "did you mean 'grid'"),
    ('[parameters]\n"cable.insulation_thicknes" = { min = 2.5e-3, max = 3.4e-3, steps = 3 }\n',
     'parameters."cable.insulation_thicknes"', "did you mean 'insulation_thickness'"),
    ('[parameters]\n"cabel.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3, steps = 3 }\n',
     'parameters."cabel.insulation_thickness"', "did you mean 'cable'"),
    ('[parameters]\n"cable.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3 }\n',
     'parameters."cable.insulation_thickness".steps', "missing"),
    ('[parameters]\n"cable.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3, step = 3 }\n',
     'parameters."cable.insulation_thickness".step', "did you mean 'steps'"),
    ('[design]\nkind = "list"\n[parameters]\n"cable.insulation_thickness" = { values = [3e-3, 3.1e-3] }\n'
     '"cable.seed" = { values = [1] }\n', "parameters", "same number of values"),
    ('[design]\nkind = "lhs"\n[parameters]\n"cable.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3 }\n',
     "design.n", "missing"),
    ('[parameters]\n"cable.insulation_thickness" = { values = [3e-3] }\n[links]\n'
     '"controller.target_position" = "cable.insulation_thicknes"\n', 'links."controller.target_position"',
     "did you mean 'cable.insulation_thickness'"),
])
def test_spec_errors_name_file_key_and_suggestion(tmp_path, body, key, expected):
    path = write_spec(tmp_path, body)
    with pytest.raises(ScenarioError) as info:
        sweep_module.load_spec(path)
    assert info.value.key == key and expected in info.value.message and str(path) in str(info.value)


def test_designs_ids_and_replicate_seeds(tmp_path):
    grid = sweep_module.load_spec(write_spec(tmp_path, GRID))
    runs = grid.runs()
    assert [r.parameters["cable.insulation_thickness"] for r in runs] == [2.6e-3, 2.6e-3, 3.4e-3, 3.4e-3]
    assert [r.seed for r in runs] == [1, 2, 1, 2] and grid.seed_parameter == "cable.seed"
    assert all(r.overrides["cable.seed"] == r.seed for r in runs)
    assert len({r.run_id for r in runs}) == 4
    assert [r.run_id for r in sweep_module.load_spec(write_spec(tmp_path, GRID, "again.toml")).runs()] == \
        [r.run_id for r in runs]  # stable ids
    lhs = sweep_module.load_spec(write_spec(tmp_path, """
        [design]
        kind = "lhs"
        n = 8
        seed = 3
        [parameters]
        "cable.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3 }
        "cable.insulation_yield_stress" = { min = 8e6, max = 1.2e7, log = true }
        """, "lhs.toml"))
    points = lhs.points()
    thickness = np.array([p["cable.insulation_thickness"] for p in points])
    assert len(points) == 8 and points == lhs.points()  # seeded
    strata = np.floor((thickness - 2.5e-3) / (0.9e-3 / 8)).astype(int)
    assert sorted(strata) == list(range(8))  # one point per stratum: a Latin hypercube
    assert all(8e6 <= p["cable.insulation_yield_stress"] <= 1.2e7 for p in points)
    listed = sweep_module.load_spec(write_spec(tmp_path, """
        [design]
        kind = "list"
        [parameters]
        "cable.insulation_thickness" = { values = [2.5e-3, 3.0e-3] }
        "controller.target_position" = { values = [2.0e-3, 2.4e-3] }
        """, "list.toml"))
    assert listed.points() == [{"cable.insulation_thickness": 2.5e-3, "controller.target_position": 2.0e-3},
                               {"cable.insulation_thickness": 3.0e-3, "controller.target_position": 2.4e-3}]


def test_worker_cache_loads_each_fmu_once(tmp_path):
    spec = sweep_module.load_spec(write_spec(tmp_path, GRID))
    from cosim.sweep.session import task_of

    tasks = [{**task_of(r, cosim.scenario.read(spec.scenario)), "isolate": False} for r in spec.runs()[:2]]  # not in a child
    sweep_module.execute(tasks[0])
    cache = sweep_module.worker_cache()
    slaves = dict(cache._slaves)
    out = sweep_module.execute(tasks[1])
    assert out["row"]["status"] == "ok" and len(cache) == 3 and cache._slaves == slaves  # the same instances
    cache.close()  # a worker frees them at exit; this process goes on


def test_a_sweep_on_this_machine_extracts_each_fmu_once_and_runs_it_in_place(tmp_path):
    import io

    import pandas as pd

    from cosim.sweep.bundle import LocalFiles
    from cosim.sweep.session import task_of

    spec = sweep_module.load_spec(write_spec(tmp_path, GRID))
    runs = spec.runs()[:2]
    files = LocalFiles()
    try:
        tasks = [files.localized(task_of(r, cosim.scenario.read(spec.scenario))) for r in runs]
        placed = [task["scenario"].files for task in tasks]
        assert set(placed[0]) == {"ServoMotor", "GearTrain", "CablePlant"} and placed[0] == placed[1]  # once
        assert all((Path(folder) / "modelDescription.xml").is_file() for folder in placed[0].values())
        out = sweep_module.execute(tasks[0])
        alone = cosim.run(spec.scenario, runs[0].overrides, write_files=False)  # the FMU archives, extracted per run
        assert pd.read_parquet(io.BytesIO(out["frame"])).equals(alone.frame)
    finally:
        files.close()
    assert not files.cache.folder.exists()


# ---- executors --------------------------------------------------------------------------------------


def test_executors_give_identical_runs(tmp_path, monkeypatch):
    from cosim.sweep.bundle import LocalFiles

    localized = []  # this machine's executors hand the runs FMUs extracted once a sweep (Dask ships them)
    original = LocalFiles.localized
    monkeypatch.setattr(LocalFiles, "localized", lambda self, task: localized.append(original(self, task)) or
                        localized[-1])
    spec = sweep_module.load_spec(write_spec(tmp_path, GRID))
    results = {}
    for executor in ("serial", "pool", "dask"):
        results[executor] = cosim.sweep(spec, executor, workers=2, folder=tmp_path / executor, progress=False)
    assert len(localized) == 8 and all(set(task["scenario"].files) == {"ServoMotor", "GearTrain", "CablePlant"}
                                       for task in localized)
    reference = results["serial"].summary
    assert len(reference) == 4 and (reference.status == "ok").all()
    frames = {run_id: results["serial"].frame(run_id) for run_id in reference.run_id}
    # the seeds matter: replicates of one thickness differ
    assert not frames[reference.run_id[0]].equals(frames[reference.run_id[1]])
    for executor in ("pool", "dask"):
        summary = results[executor].summary
        assert summary.worker.nunique() <= 2
        volatile = ["wall_time_s", "worker"]
        assert summary.drop(columns=volatile).equals(reference.drop(columns=volatile)), executor
        for run_id, frame in frames.items():
            assert results[executor].frame(run_id).equals(frame), (executor, run_id)  # bit-identical


def test_a_run_whose_worker_died_runs_again_once_then_is_an_error():
    """A cluster's run lost with its worker (KilledWorker, lost files): submitted again, alone; twice lost: an
    error row, and the sweep goes on."""
    import concurrent.futures as cf

    from cosim.sweep.executors import Futures

    class WorkerDied(Exception):
        pass

    attempts: dict[str, int] = {}

    def run(task):
        attempts[task["run_id"]] = attempts.get(task["run_id"], 0) + 1
        if task["run_id"] == "lost twice" or (task["run_id"] == "lost once" and attempts["lost once"] == 1):
            raise WorkerDied("its worker was killed")
        return {"row": {"run_id": task["run_id"], "status": "ok"}, "frame": None}

    tasks = [{"run_id": name, "index": k, "point": k, "replicate": 0, "seed": 1, "parameters": {}}
             for k, name in enumerate(["fine", "lost once", "lost twice"])]
    with cf.ThreadPoolExecutor(2) as pool:
        futures = Futures(lambda task: pool.submit(run, task), lambda fs: cf.wait(fs, return_when=cf.FIRST_COMPLETED).done,
                          4, lambda *_: None, broken=(WorkerDied,))
        rows = {out["row"]["run_id"]: out["row"] for out in futures.map_unordered(iter(tasks))}
    assert attempts == {"fine": 1, "lost once": 2, "lost twice": 2}
    assert rows["fine"]["status"] == rows["lost once"]["status"] == "ok"
    assert rows["lost twice"]["status"] == "error" and "WorkerDied: its worker was killed" in rows["lost twice"]["error"]


# ---- resume after kill -9 ---------------------------------------------------------------------------


def test_resume_after_kill_minus_9_recomputes_nothing_finished(tmp_path):
    spec_path = write_spec(tmp_path, """
        [design]
        kind = "grid"
        replicates = 2
        [parameters]
        "cable.insulation_thickness" = { min = 2.5e-3, max = 3.4e-3, steps = 8 }
        """)
    folder = tmp_path / "out"
    # the killed process cannot remove the FMU folders it extracted: give it a temporary directory of its own
    (tmp_path / "killed_tmp").mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "cosim.sweep", str(spec_path), "-o", str(folder),
                             "--executor", "serial", "-q"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env={**os.environ, "TMPDIR": str(tmp_path / "killed_tmp")})
    summary = folder / sweep_module.SUMMARY_FILE
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        if summary.is_file() and summary.read_bytes().count(b"\n") >= 4:
            break
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    before = sweep_module.read_rows(folder)
    assert 4 <= len(before) < 16
    lines_before = summary.read_bytes()
    mtimes = {r["run_id"]: sweep_module.frame_file(folder, r["run_id"]).stat().st_mtime_ns for r in before}
    with open(summary, "ab") as handle:  # what a writer killed in the middle of a line would leave
        handle.write(b'{"run_id": "0123456789ab", "index": 3, "stat')

    with pytest.raises(sweep_module.SweepError, match="--resume"):
        cosim.sweep(spec_path, "serial", folder=folder, progress=False)
    result = cosim.sweep(spec_path, "serial", folder=folder, resume=True, progress=False)
    finished = {r["run_id"] for r in before}
    assert set(result.computed).isdisjoint(finished)
    assert len(result.computed) == 16 - len(before)
    summary_frame = result.summary
    assert len(summary_frame) == 16 and summary_frame.run_id.is_unique
    assert sorted(summary_frame["index"]) == list(range(16))
    assert set(summary_frame.run_id) == {r.run_id for r in sweep_module.load_spec(spec_path).runs()}
    assert summary.read_bytes().startswith(lines_before)  # nothing written before was rewritten
    for run_id, mtime in mtimes.items():
        assert sweep_module.frame_file(folder, run_id).stat().st_mtime_ns == mtime
    assert all(sweep_module.frame_file(folder, i).is_file() for i in summary_frame.run_id)
    assert all(line for line in summary.read_bytes().split(b"\n")[:-1])  # the partial line is gone
    assert len(summary.read_bytes().splitlines()) == 16
    again = cosim.sweep(spec_path, "serial", folder=folder, resume=True, progress=False)
    assert again.computed == [] and len(again.summary) == 16
    assert (folder / sweep_module.SUMMARY_CSV).read_text().count("\n") == 17


# ---- failure isolation ------------------------------------------------------------------------------

FAULT_BLOCK = '''
from cosim.blocks import PythonBlock, output, parameter


class BadTorque(PythonBlock):
    """Emits `value` as the gear's torque from t = 0.5 s on: 1e308 N.m makes the GearTrain fail; a
    negative value is refused by the block's own code (a Python exception in a user's block)."""

    VARIABLES = [parameter("value", 0.0, "N.m"), output("tau", "N.m")]

    def compute(self, time):
        if self.values[self.i_value] < 0:
            raise RuntimeError("BadTorque refuses a negative torque")
        self.values[self.i_tau] = self.values[self.i_value] if time >= 0.5 - 1e-12 else 0.0
'''


@pytest.fixture
def faulty_scenario(tmp_path, monkeypatch):
    (tmp_path / "sweep_fault_block.py").write_text(FAULT_BLOCK)
    monkeypatch.syspath_prepend(str(tmp_path))  # inherited by the pool's spawned workers
    text = DEFAULT.read_text().replace('"motor.tau -> gear.tau",', '"bad.tau -> gear.tau",')
    text += '\n[components.bad]\nblock = "sweep_fault_block:BadTorque"\n'
    # the blade rotates at the end: a stripping operation, so `success` is defined (and 0 for a failure)
    text += '\n[[events]]\ntime = 0.9\nset = "cable.rotation_speed"\nvalue = 5.0\n'
    scenario = tmp_path / "faulty.toml"
    scenario.write_text(text)
    return scenario


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # axes up to the injected 1e308
def test_failing_runs_are_recorded_and_the_others_complete(tmp_path, faulty_scenario):
    spec_path = write_spec(tmp_path, """
        [design]
        kind = "list"
        [parameters]
        "bad.value" = { values = [0.0, 1e308, 0.001, -1.0] }
        "cable.insulation_thickness" = { values = [3.0e-3, 3.0e-3, 3.1e-3, 3.2e-3] }
        [overrides]
        "simulation.stop" = 1.0
        """, scenario=faulty_scenario)
    for executor in ("serial", "pool"):
        folder = tmp_path / executor
        result = cosim.sweep(spec_path, executor, workers=2, folder=folder, progress=False)
        summary = result.summary
        assert list(summary.status) == ["ok", "failed", "ok", "failed"], executor
        failed, error = summary.iloc[1], summary.iloc[3]
        assert "component 'gear' failed at t = 0.5" in failed.error and failed.success == 0.0
        # a Python block's exception fails its run like an FMU's error: the block named, the rows kept
        assert "component 'bad' failed at t = 0 s with a Python exception (RuntimeError): BadTorque refuses " \
               "a negative torque" in error.error
        assert result.frame(failed.run_id).index[-1] == pytest.approx(0.5)  # the rows before the failure
        assert summary.iloc[[0, 2]].error.tolist() == ["", ""]
    # the command line: exit code 1 when some runs failed, and a resume retries nothing by default
    code = sweep_module.cli.main([str(spec_path), "-o", str(tmp_path / "serial"), "--executor", "serial", "--resume",
                                  "-q"])
    assert code == 1
    # the report of this folder: figures per (metric, swept parameter) and the failures listed
    text, files = cosim.report.report(tmp_path / "serial")
    names = {f.name for f in files}
    assert {"success__bad.value.png", "force_rmse_N__bad.value.png" if "force_rmse_N" in summary else
            "peak_force_N__bad.value.png", "overview__cable.insulation_thickness.png", "report.md"} <= names
    assert "Runs that failed (2)" in text and "BadTorque refuses a negative torque" in text


def test_a_design_value_the_model_refuses_is_a_spec_error(tmp_path, faulty_scenario):
    """Every design point is checked against the declared ranges when the spec is loaded, before
    anything runs: the message names the point, the parameter and the range."""
    spec_path = write_spec(tmp_path, """
        [design]
        kind = "list"
        [parameters]
        "cable.insulation_thickness" = { values = [3.0e-3, -1.0] }
        """, scenario=faulty_scenario)
    with pytest.raises(ScenarioError) as info:
        sweep_module.load_spec(spec_path)
    assert info.value.key == 'parameters."cable.insulation_thickness"'
    assert "design point 1" in str(info.value) and "outside the declared range" in str(info.value)
    assert info.value.line == next(k + 1 for k, line in enumerate(spec_path.read_text().splitlines())
                                   if line.startswith('"cable.insulation_thickness"'))
    proc = subprocess.run([sys.executable, "-m", "cosim.sweep", str(spec_path), "-o", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and not (tmp_path / "out").exists()


def test_report_of_a_grid(tmp_path):
    """A feed without a strip (the default scenario) has no success: the report shows the metrics
    against the parameter and no success rate (not a 0 % one)."""
    result = cosim.sweep(write_spec(tmp_path, GRID), "serial", folder=tmp_path / "grid", progress=False)
    text, files = cosim.report.report(result.folder)
    assert "Success rate" not in text and "success" not in result.summary
    assert "## Against cable.insulation_thickness" in text and "- conductor damage: mean 0 m" in text
    assert all(f.stat().st_size > 1000 for f in files if f.suffix == ".png")
    assert "peak_force_N__cable.insulation_thickness.png" in {f.name for f in files}
    stats = cosim.report.metric_stats(result.summary, "peak_force_N", "cable.insulation_thickness")
    assert list(stats.runs) == [2, 2] and list(stats.n) == [2, 2]
    for value, group in result.summary.groupby("cable.insulation_thickness"):
        row = stats[stats["cable.insulation_thickness"] == value].iloc[0]
        assert row["mean"] == pytest.approx(group.peak_force_N.mean()) and row["std"] == pytest.approx(group.peak_force_N.std())


# ---- the notebook -----------------------------------------------------------------------------------


def test_notebook_runs_in_a_jupyter_kernel(tmp_path, monkeypatch):
    import nbformat
    from nbclient import NotebookClient

    # a kernel spec for this interpreter (the venv's), so that no installed 'python3' spec is needed
    kernel_dir = tmp_path / "jupyter" / "kernels" / "cosim-test"
    kernel_dir.mkdir(parents=True)
    (kernel_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "cosim test kernel", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    monkeypatch.setenv("COSIM_NOTEBOOK_OUT", str(tmp_path / "notebook_sweep"))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    notebook = nbformat.read(ROOT / "notebooks" / "insulation_sweep.ipynb", as_version=4)
    # the 60 s budget is a per-cell limit of the kernel client, not a timing assertion
    # (speed is measured in benchmarks/); it took ~13 s here
    NotebookClient(notebook, timeout=60, kernel_name="cosim-test",
                   resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    images = [sum("image/png" in o.get("data", {}) for o in cell.outputs) for cell in code]
    run_cell = next(k for k, cell in enumerate(code) if cell.source.startswith("run = cosim.run("))
    assert images[run_cell] >= 4  # the result's figures, inline
    backend = code[run_cell + 1].outputs[0]["data"]["text/plain"]
    assert "inline" in backend  # plotting did not switch the notebook's backend
    assert sum(images) >= images[run_cell] + 2  # and the notebook's own figures after it
    summary = sweep_module.open_sweep(tmp_path / "notebook_sweep").summary
    assert len(summary) == 8 and (summary.status == "ok").all()


# ---- the command line -------------------------------------------------------------------------------


def test_cosim_sweep_and_report_have_useful_help():
    for command in ("sweep", "report"):
        proc = subprocess.run([sys.executable, "-m", "cosim.cli", command, "--help"], capture_output=True, text=True,
                              timeout=120)
        assert proc.returncode == 0 and "usage: cosim " + command in proc.stdout
        assert "--output" in proc.stdout


# ---- cosim compare: a sweep on the pool and on Dask ----------------------------------------------


def run_on_a_terminal(args: list[str], timeout: float = 600) -> tuple[int, str]:
    """Run a command with its stderr on a pseudo-terminal (a progress bar draws only there)."""
    import pty

    master, slave = pty.openpty()
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=slave, cwd=ROOT)
    os.close(slave)
    chunks = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            data = os.read(master, 65536)
        except OSError:  # the child closed its end
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(timeout=60), b"".join(chunks).decode("utf-8", "replace")


def test_compare_runs_on_the_pool_and_on_dask_with_progress_and_resume(tmp_path):
    # the jump scenario to 2.5 s (its stiffness jump at 2 s and the settling after it): the claims are
    # the executors', not the scenario's length
    jump = tmp_path / "constant_force_stiffness_jump.toml"
    text = (ROOT / "scenarios" / "constant_force_stiffness_jump.toml").read_text()
    assert "\nstop = 4.0\n" in text and "\ntime = 2.0\n" in text
    jump.write_text(text.replace("\nstop = 4.0\n", "\nstop = 2.5\n"))
    base = [sys.executable, "-m", "cosim.cli", "compare", str(jump), "-n", "2", "--controllers",
            "rls_impedance,pid_force", "-j", "2"]
    code, terminal = run_on_a_terminal(base + ["-o", str(tmp_path / "pool")])
    assert code == 0, terminal
    assert "process pool of 2 workers" in terminal and "100%" in terminal and "4/4" in terminal  # tqdm's bar
    dask = subprocess.run(base + ["--dask", "local", "-o", str(tmp_path / "dask")], capture_output=True, text=True,
                          timeout=600, cwd=ROOT)
    assert dask.returncode == 0, dask.stderr
    assert "Dask: 2 worker threads" in dask.stderr and "runs/min" in dask.stderr  # progress lines off a terminal
    assert (tmp_path / "pool" / "table.csv").read_text() == (tmp_path / "dask" / "table.csv").read_text()
    trials = tmp_path / "pool" / "trials"
    lines = (trials / sweep_module.SUMMARY_FILE).read_bytes()
    frames = {p.name: p.stat().st_mtime_ns for p in (trials / "runs").iterdir()}
    again = subprocess.run(base + ["-o", str(tmp_path / "pool"), "--resume"], capture_output=True, text=True,
                           timeout=600, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert (trials / sweep_module.SUMMARY_FILE).read_bytes() == lines  # nothing recomputed
    assert {p.name: p.stat().st_mtime_ns for p in (trials / "runs").iterdir()} == frames
    assert again.stdout.splitlines()[:4] == dask.stdout.splitlines()[:4]  # the same table
    refused = subprocess.run(base + ["-o", str(tmp_path / "pool")], capture_output=True, text=True, timeout=600,
                             cwd=ROOT)
    assert refused.returncode == 2 and "--resume" in refused.stderr and "Traceback" not in refused.stderr
    text, _ = cosim.report.report(trials)
    assert "## Variants" in text and "| rls_impedance | 2 | 0 |" in text
    # a smaller design resumed in the same folder: its table has its own runs only
    smaller = subprocess.run(base[:5] + ["-n", "1", "--controllers", "rls_impedance", "-o", str(tmp_path / "pool"),
                                         "--resume", "-q"], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert smaller.returncode == 0, smaller.stderr
    table = (tmp_path / "pool" / "table.csv").read_text().splitlines()
    assert len(table) == 2 and table[1].startswith("rls_impedance,1,")


# ---- overrides and variants in specs ------------------------------------------------------------


def test_a_quoted_override_path_sets_one_parameter_and_a_table_replaces_them(tmp_path):
    from cosim.runner import structure_of

    full = ROOT / "scenarios" / "full_operation.toml"
    spec = sweep_module.load_spec({"scenario": str(full), "design": {"kind": "list"},
                                   "parameters": {"cable.insulation_thickness": {"values": [3.0e-3]}},
                                   "overrides": {"components.controller.parameters.detect_conductor": 0.0}})
    start = structure_of(full, spec.runs()[0].overrides).components["controller"].start_values
    assert start == {"detect_conductor": 0.0, "insulation_thickness_measured": 3.3e-3}
    spec = sweep_module.load_spec({"scenario": str(full), "design": {"kind": "list"},
                                   "parameters": {"cable.insulation_thickness": {"values": [3.0e-3]}},
                                   "overrides": {"components": {"controller": {"parameters": {"detect_conductor": 0.0}}}}})
    assert structure_of(full, spec.runs()[0].overrides).components["controller"].start_values == {"detect_conductor": 0.0}


def test_a_key_set_by_a_variant_and_by_the_overrides_is_refused(tmp_path):
    path = write_spec(tmp_path, """
        [design]
        kind = "grid"
        [overrides]
        "controller.feed_speed" = 1e-3
        [variants]
        slow = { "controller.feed_speed" = 5e-4 }
        fast = { "controller.feed_speed" = 4e-3 }
        """)
    with pytest.raises(ScenarioError) as info:
        sweep_module.load_spec(path)
    assert info.value.key == "variants.slow" and "[overrides] sets too" in str(info.value)


def test_variants_are_paired_by_point_and_replicate(tmp_path):
    """Two variants on a grid with replicates: the report's Wilcoxon test pairs the runs that share
    the point and the seed (not every replicate with every other), and a resumed folder whose spec
    lists the variants in another order still reports."""
    from cosim.stats import paired_wilcoxon, variant_table

    body = """
        [design]
        kind = "grid"
        replicates = 2
        seed_parameter = "cable.seed"
        [parameters]
        "cable.insulation_thickness" = {{ values = [2.6e-3, 3.0e-3, 3.4e-3] }}
        [overrides]
        "simulation.stop" = 0.8
        "cable.unevenness_amplitude" = 0.3
        [variants]
        {first} = {{ "controller.feed_speed" = {first_speed} }}
        {second} = {{ "controller.feed_speed" = {second_speed} }}
        """
    spec = write_spec(tmp_path, body.format(first="slow", first_speed=1.5e-3, second="fast", second_speed=2.5e-3))
    result = cosim.sweep(spec, "serial", folder=tmp_path / "v", progress=False)
    summary = result.summary
    assert len(summary) == 12 and set(summary.variant) == {"slow", "fast"}
    table = variant_table(summary, ["peak_force_N"], reference="slow").set_index("variant")
    slow = summary[summary.variant == "slow"].set_index(["point", "replicate"]).peak_force_N
    fast = summary[summary.variant == "fast"].set_index(["point", "replicate"]).peak_force_N.loc[slow.index]
    assert table.loc["fast", "peak_force_N_p_vs_slow"] == paired_wilcoxon(slow, fast)  # six pairs
    again = write_spec(tmp_path, body.format(first="fast", first_speed=2.5e-3, second="slow", second_speed=1.5e-3),
                       name="again.toml")
    resumed = cosim.sweep(again, "serial", folder=tmp_path / "v", resume=True, progress=False)
    assert resumed.computed == []
    text, _ = cosim.report.report(tmp_path / "v")
    assert "Wilcoxon signed-rank against fast" in text and "| slow | 6 | 0 |" in text


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"}
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", str(write_spec(tmp_path, GRID)), "--dask",
                           "tcp://127.0.0.1:9", "-o", str(tmp_path / "out"), "-q"], capture_output=True, text=True,
                          timeout=120, env=env, cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in proc.stderr
