"""Nothing lost: a run records into chunks of bounded size streamed to disk; SIGINT and SIGTERM end
a run with its rows (status `interrupted`, exit 130/143, no traceback, no folder left behind); an
FMU that crashes its process (a real SIGSEGV, tests/models/types_feedthrough fail_phase = 9) fails
its run with the component named and the rows before kept — in `cosim run`, in serial and pool
sweeps and in their resume."""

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
import pandas as pd
import pyarrow.parquet as pq
import pytest

import cosim
import cosim.recording
from cosim.recording import MemoryRecord
from cosim.runner import RunFailed

from conftest import fmu

ROOT = Path(__file__).resolve().parent.parent


def _scenario(tmp_path: Path, parameters: str = "", stop: float = 0.1, step: float = 0.01, name="crash.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(f"""
        [simulation]
        stop = {stop}
        step = {step}

        [components.ft]
        fmu = "{fmu('TypesFeedthrough')}"
        parameters = {{ {", ".join(["real_in = 1.5"] + ([parameters] if parameters else []))} }}
        """))
    return path


_STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_process_outlives_its_test():
    """A test that fails while its `cosim` runs (a timeout) kills it and its children."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def _cosim(args, tmp_path: Path, **popen):
    """`cosim` in a process of its own session (its own process group, as a shell's job) with a
    TMPDIR of its own, so that what it leaves there can be seen."""
    scratch = tmp_path / "tmpdir"
    scratch.mkdir(exist_ok=True)
    env = {**os.environ, "TMPDIR": str(scratch)}
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=True, **popen)
    _STARTED.append(proc)
    return proc, scratch


# ---- bounded memory: chunks ------------------------------------------------------------------------


def test_the_record_goes_to_its_sink_in_chunks_of_bounded_size_and_the_rows_are_those_of_one_block(tmp_path,
                                                                                                   monkeypatch):
    text = _scenario(tmp_path, stop=2.0, step=0.001).read_text()
    whole = cosim.run(text, write_files=False).frame  # 2001 rows: one chunk of CHUNK_BYTES
    appended = []

    class Counting(MemoryRecord):
        def append(self, block):
            appended.append(len(block))
            super().append(block)

    monkeypatch.setattr(cosim.recording, "CHUNK_BYTES", 8 * 1024)  # a few dozen rows per chunk
    from cosim.runner import finish, simulate, structure_of

    structure = structure_of(text)
    sink = Counting()
    outcome = simulate(structure, sink)
    width = len(structure.recorded) + 1
    assert outcome.status == "ok" and len(appended) > 10
    assert max(appended) == max(16, 8 * 1024 // (8 * width))  # each chunk as large as the budget allows
    frame = finish(structure, sink, outcome, Path("."), "parquet", write_files=False, plot=False).frame
    pd.testing.assert_frame_equal(frame, whole)  # bit-identical to the run kept in one chunk


def test_a_record_larger_than_the_frame_budget_is_streamed_into_row_groups_not_loaded(tmp_path, monkeypatch):
    text = _scenario(tmp_path, stop=2.0, step=0.001).read_text()
    cosim.run(text, output=tmp_path / "whole")
    whole = cosim.results.read_frame(tmp_path / "whole")  # the file of a record loaded and written at once
    monkeypatch.setattr(cosim.recording, "CHUNK_BYTES", 8 * 1024)
    monkeypatch.setattr(cosim.recording, "FRAME_BYTES", 64 * 1024)
    monkeypatch.setattr(cosim.recording, "ROW_GROUP_BYTES", 16 * 1024)
    result = cosim.run(text, output=tmp_path / "out")
    assert len(result.frame) == 0 and any("not loaded" in w for w in result.warnings)
    meta = json.loads((tmp_path / "out" / "metadata.json").read_text())
    assert meta["rows"] == len(whole) and meta["status"] == "ok"
    assert pq.ParquetFile(tmp_path / "out" / "result.parquet").metadata.num_row_groups > 1
    back = cosim.results.read_frame(tmp_path / "out")
    pd.testing.assert_frame_equal(back, whole)
    assert not list((tmp_path / "out").glob("cosim-spool-*"))  # the spool is removed


# ---- signals ----------------------------------------------------------------------------------------


def _wait_for_rows(out: Path, proc, timeout=120.0) -> None:
    """Until the run's spool holds rows handed over (a long run is under way)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        spools = list(out.glob("cosim-spool-*/rows.f64"))
        if spools and spools[0].stat().st_size > 0:
            return
        time.sleep(0.1)
    raise AssertionError("no rows spooled")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_a_run_of_1e12_steps_with_its_rows_written_and_nothing_left_behind(tmp_path, signum):
    """1e6 s at 1 µs: the old master preallocated the whole record (a MemoryError); now it streams.
    SIGINT goes to the process group (a terminal's Ctrl-C), SIGTERM to cosim's process only."""
    scenario = _scenario(tmp_path, stop=1e6, step=1e-6)
    out = tmp_path / "out"
    proc, scratch = _cosim(["run", str(scenario), "-o", str(out)], tmp_path)
    _wait_for_rows(out, proc)
    if signum == signal.SIGINT:
        os.killpg(proc.pid, signum)
    else:
        os.kill(proc.pid, signum)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, stderr
    name = signal.Signals(signum).name
    assert f"interrupted by {name}" in stderr and "Traceback" not in stderr + stdout
    assert "status        interrupted" in stdout
    meta = json.loads((out / "metadata.json").read_text())
    frame = pd.read_parquet(out / "result.parquet")
    assert meta["status"] == "interrupted" and meta["rows"] == len(frame) > 1000
    assert np.all(np.diff(frame.index.to_numpy()) > 0) and frame.index[-1] < 1.0
    assert f"interrupted by {name}" in meta["error"]
    assert sorted(p.name for p in out.iterdir()) == ["metadata.json", "result.parquet"]  # no spool left
    assert list(scratch.iterdir()) == []  # no extracted FMU left


# ---- an FMU that crashes its process ----------------------------------------------------------------


def test_cosim_run_of_an_fmu_that_segfaults_names_it_and_keeps_the_rows_before(tmp_path):
    scenario = _scenario(tmp_path, "fail_phase = 9, fail_time = 0.05")
    out = tmp_path / "out"
    proc, scratch = _cosim(["run", str(scenario), "-o", str(out)], tmp_path)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 1, stderr
    assert "component 'ft' failed at t = 0.05 s with a crash of the process (SIGSEGV (signal 11))" in stderr
    assert "during a step (setting its inputs, DoStep)" in stderr
    assert "fault injected by fail_phase = 9" in stderr  # its last log line, written before the crash
    assert "Traceback" not in stderr
    frame = pd.read_parquet(out / "result.parquet")
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["status"] == "failed" and "SIGSEGV" in meta["error"]
    assert list(frame.index) == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04, 0.05])  # every row before the crash
    assert (frame["ft.real_out"] == 1.5).all()
    assert sorted(p.name for p in out.iterdir()) == ["metadata.json", "result.parquet"]
    assert list(scratch.iterdir()) == []  # the dead child's extracted FMU is removed


def test_the_python_api_isolates_on_request_and_raises_run_failed(tmp_path):
    scenario = _scenario(tmp_path, "fail_phase = 9, fail_time = 0.03")
    with pytest.raises(RunFailed, match="SIGSEGV") as caught:
        cosim.run(scenario, write_files=False, isolate=True)
    assert caught.value.result.frame.index[-1] == pytest.approx(0.03)
    ok = cosim.run(_scenario(tmp_path, name="ok.toml"), write_files=False, isolate=True)
    same = cosim.run(_scenario(tmp_path, name="ok.toml"), write_files=False)
    pd.testing.assert_frame_equal(ok.frame, same.frame)  # isolated or not: the same rows


SPEC = """
scenario = "{scenario}"
[design]
kind = "list"
[parameters]
"ft.fail_phase" = {{ values = [0, 9, 0, 0] }}
"ft.real_in" = {{ values = [1.0, 2.0, 3.0, 4.0] }}
"""


@pytest.mark.parametrize("executor", ["serial", "pool"])
def test_a_sweep_charges_a_crash_to_its_run_only_and_resume_finishes_the_rest(tmp_path, executor):
    scenario = _scenario(tmp_path, "fail_time = 0.05")
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(scenario=scenario))
    folder = tmp_path / executor
    result = cosim.sweep(spec, executor, workers=2, folder=folder, progress=False)
    summary = result.summary.sort_values("index")
    assert list(summary.status) == ["ok", "failed", "ok", "ok"]
    crashed = summary.iloc[1]
    assert "component 'ft' failed at t = 0.05 s with a crash of the process (SIGSEGV" in crashed.error
    assert result.frame(crashed.run_id).index[-1] == pytest.approx(0.05)
    for k in (0, 2, 3):
        assert result.frame(summary.iloc[k].run_id)["ft.real_out"].iloc[-1] == summary.iloc[k]["ft.real_in"]
    # the folder as a crash mid-sweep would leave it: two summary lines gone, then --resume
    lines = (folder / "summary.jsonl").read_text().splitlines()
    (folder / "summary.jsonl").write_text("\n".join(lines[:2]) + "\n")
    again = cosim.sweep(spec, executor, workers=2, folder=folder, resume=True, progress=False)
    assert len(again.computed) == 2 and len(again.summary) == 4
    assert sorted(again.summary.status) == ["failed", "ok", "ok", "ok"]


def test_sigterm_ends_a_serial_sweep_keeping_its_finished_runs_and_resume_finishes_it(tmp_path):
    scenario = _scenario(tmp_path, stop=1.0, step=1e-5)  # 1e5 steps: about a second per run
    spec = tmp_path / "spec.toml"
    spec.write_text(f'scenario = "{scenario}"\n[design]\nkind = "list"\n[parameters]\n'
                    '"ft.real_in" = { values = [1.0, 2.0, 3.0, 4.0] }\n')
    folder = tmp_path / "sweep"
    proc, scratch = _cosim(["sweep", str(spec), "--executor", "serial", "-o", str(folder), "-q"], tmp_path)
    summary = folder / "summary.jsonl"
    deadline = time.monotonic() + 240
    while not (summary.is_file() and summary.read_bytes().count(b"\n") >= 1):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr
    rows = [json.loads(line) for line in summary.read_text().splitlines()]
    assert 1 <= len(rows) < 4 and all(r["status"] == "ok" for r in rows)  # the run cut short is not recorded
    assert list(scratch.iterdir()) == []
    again, _ = _cosim(["sweep", str(spec), "--executor", "serial", "-o", str(folder), "--resume", "-q"], tmp_path)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert sorted(json.loads(line)["ft.real_in"] for line in summary.read_text().splitlines()) == [1.0, 2.0, 3.0, 4.0]


# ---- trust: what an archive may write --------------------------------------------------------------


@pytest.mark.parametrize("entry", ["../../{marker}", "/tmp/{marker}"])
def test_an_fmu_archive_with_an_entry_pointing_outside_its_folder_writes_nothing_outside(tmp_path, entry):
    """Zip slip: an entry named ../x or /x never lands beside the extraction folder or at the root:
    fmpy's extraction refuses the archive (the run fails naming the FMU and the entry), or the
    entry stays inside."""
    import shutil
    import zipfile

    evil = tmp_path / "evil" / "Evil.fmu"
    evil.parent.mkdir()
    shutil.copy(fmu("TypesFeedthrough"), evil)
    marker = f"cosim-zip-slip-{os.getpid()}.txt"
    with zipfile.ZipFile(evil, "a") as archive:
        archive.writestr(entry.format(marker=marker), "outside")
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    path = tmp_path / "evil.toml"
    path.write_text(_scenario(tmp_path).read_text().replace(str(fmu("TypesFeedthrough")), str(evil)))
    proc, tmpdir = _cosim(["run", str(path), "-o", str(tmp_path / "out")], tmp_path, cwd=scratch)
    stdout, stderr = proc.communicate(timeout=300)
    if proc.returncode:
        assert proc.returncode == 1 and "Illegal path" in stderr and str(evil) in stderr, stderr
    places = (tmp_path, tmpdir, tmpdir.parent, Path("/tmp"), scratch, scratch.parent, evil.parent, ROOT)
    assert [p for p in places if (p / marker).exists()] == [] and list(tmpdir.iterdir()) == []


# ---- plausibility -----------------------------------------------------------------------------------


def test_a_value_outside_a_scenarios_bound_fails_the_run_naming_variable_and_time(tmp_path):
    """real_out = real_in * gain jumps from 1.5 to 3 at t = 0.05 s (an event): above the scenario's
    bound of 2, the run ends there, the rows up to the one that shows it kept."""
    text = _scenario(tmp_path, stop=1.0, step=0.01).read_text()
    text += '\n[bounds]\n"ft.real_out" = { max = 2.0 }\n\n[[events]]\ntime = 0.05\nset = "ft.real_in"\nvalue = 3.0\n'
    with pytest.raises(RunFailed) as caught:
        cosim.run(text, output=tmp_path / "out")
    message = str(caught.value)
    assert "component 'ft' failed at t = 0.05 s with an implausible value: real_out = 3 is outside [-inf, 2]" in message
    assert "[bounds]" in message  # where the bound comes from
    frame = pd.read_parquet(tmp_path / "out" / "result.parquet")
    assert frame.index[-1] == pytest.approx(0.05) and frame["ft.real_out"].iloc[-1] == 3.0
    assert (frame["ft.real_out"].iloc[:-1] == 1.5).all()
    # the same bound on a run that stays inside it: ok
    assert cosim.run(text.replace("value = 3.0", "value = 1.9"), write_files=False).ok


def test_ctrl_c_lets_a_pools_runs_in_flight_finish_and_resume_runs_the_rest(tmp_path):
    scenario = _scenario(tmp_path, stop=1.5, step=1e-5)  # 1.5e5 steps: a second or two per run
    spec = tmp_path / "spec.toml"
    spec.write_text(f'scenario = "{scenario}"\n[design]\nkind = "list"\n[parameters]\n'
                    '"ft.real_in" = { values = [1.0, 2.0, 3.0, 4.0] }\n')
    folder = tmp_path / "sweep"
    proc, scratch = _cosim(["sweep", str(spec), "--executor", "pool", "-j", "2", "-o", str(folder), "-q"], tmp_path)
    deadline = time.monotonic() + 240
    while not [p for p in scratch.glob("cosim-run-*/rows.f64")]:  # the first runs are under way
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the sweep and its workers
    time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)  # and an impatient second one (it once left the pool waiting for good)
    stdout, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    rows = [json.loads(line) for line in (folder / "summary.jsonl").read_text().splitlines()]
    assert len(rows) >= 2 and all(r["status"] == "ok" for r in rows)  # the runs in flight finished
    assert list(scratch.iterdir()) == []
    again, _ = _cosim(["sweep", str(spec), "--executor", "pool", "-j", "2", "-o", str(folder), "--resume", "-q"],
                      tmp_path)
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert len((folder / "summary.jsonl").read_text().splitlines()) == 4


def test_a_signal_while_a_chunk_is_handed_over_neither_loses_nor_repeats_a_row(tmp_path, monkeypatch):
    """Ctrl-C arriving while a chunk goes to the sink (here: the moment it is in) waits until the
    chunk is emptied: the rows so far, each once, with their times."""
    from cosim.runner import RunInterrupted

    text = _scenario(tmp_path, stop=2.0, step=0.001).read_text()
    whole = cosim.run(text, write_files=False).frame
    monkeypatch.setattr(cosim.recording, "CHUNK_BYTES", 8 * 1024)
    appended = []

    class Interrupting(MemoryRecord):
        def append(self, block):
            super().append(block)
            appended.append(len(block))
            if len(appended) == 3:
                os.kill(os.getpid(), signal.SIGINT)  # delivered at once to this (the main) thread

    monkeypatch.setattr("cosim.runner.MemoryRecord", Interrupting)
    with pytest.raises(RunInterrupted) as caught:
        cosim.run(text, write_files=False)
    frame = caught.value.result.frame
    assert len(frame) == sum(appended[:3]) > 0  # the three chunks, none twice
    pd.testing.assert_frame_equal(frame, whole.iloc[:len(frame)])


def test_a_non_finite_output_nobody_reads_fails_the_run_where_it_appears(tmp_path):
    """The master stops at a non-finite connected output; one that is only recorded is found when
    its chunk is handed over: the same failure, at its time, the rows up to it kept."""
    text = _scenario(tmp_path, "nonfinite_time = 0.05").read_text()
    with pytest.raises(RunFailed, match=r"component 'ft' failed at t = 0.05 s with a non-finite output: "
                                        r"real_out = nan") as caught:
        cosim.run(text, write_files=False)
    frame = caught.value.result.frame
    assert frame.index[-1] == pytest.approx(0.05) and np.isnan(frame["ft.real_out"].iloc[-1])
    assert np.isfinite(frame["ft.real_out"].iloc[:-1]).all()


def test_a_sweep_folder_that_is_a_file_is_a_mistake_not_a_traceback(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'scenario = "{_scenario(tmp_path)}"\n[design]\nkind = "list"\n[parameters]\n'
                    '"ft.real_in" = { values = [1.0] }\n')
    (tmp_path / "afile").write_text("")
    proc, _ = _cosim(["sweep", str(spec), "-o", str(tmp_path / "afile"), "-q"], tmp_path)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "cannot be made" in stderr and "Traceback" not in stderr
