"""One sweep per folder: the folder's lock between two real processes (a second sweep refuses, the
first completes unmixed; a sweep killed with kill -9 leaves no stuck lock), run ids that cover
everything that determines a run, and the removal of the scratch folders of dead processes."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

import cosim
import cosim.sweep as sweep_module
from cosim import scratch

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def oscillator(tmp_path, test_fmus) -> Path:
    """tests/models/oscillator.toml with its FMUs by absolute path, in a folder of the test's own."""
    text = (ROOT / "tests" / "models" / "oscillator.toml").read_text()
    text = text.replace('"../../build/test_fmus/Mass.fmu"', json.dumps(test_fmus["Mass"]))
    text = text.replace('"../../build/test_fmus/SpringDamper.fmu"', json.dumps(test_fmus["SpringDamper"]))
    path = tmp_path / "oscillator.toml"
    path.write_text(text)
    return path


def write_spec(path: Path, scenario: Path, body: str) -> Path:
    path.write_text(f"scenario = {json.dumps(str(scenario))}\n" + textwrap.dedent(body))
    return path


# four runs of ~1.5 s each (6 s simulated at 0.1 ms): long enough for a second sweep to start meanwhile
SLOW = """
[design]
kind = "grid"
[parameters]
"mass.x0" = { values = [0.1, 0.2, 0.3, 0.4] }
[overrides]
"simulation.stop" = 6.0
"""


def start_sweep(spec: Path, folder: Path, tmpdir: Path) -> subprocess.Popen:
    """`cosim sweep` in a process of its own, serial, with a temporary directory of its own (a killed
    process cannot remove the FMU folders it extracted)."""
    tmpdir.mkdir(exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "cosim.sweep", str(spec), "-o", str(folder), "--executor",
                             "serial", "-q"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "TMPDIR": str(tmpdir)})


def wait_for(condition, proc: subprocess.Popen, timeout: float = 90):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if condition():
            return
        time.sleep(0.02)
    output = proc.communicate() if proc.poll() is not None else ""
    raise AssertionError(f"gave up waiting (the sweep exited {proc.poll()}): {output}")


def lock_holder(folder: Path) -> dict:
    try:
        return json.loads((folder / sweep_module.store.LOCK_FILE).read_text())
    except (OSError, ValueError):
        return {}


# ---- the lock -------------------------------------------------------------------------------------


def test_a_second_sweep_on_a_locked_folder_refuses_and_the_first_completes_unmixed(tmp_path, oscillator):
    spec = write_spec(tmp_path / "slow.toml", oscillator, SLOW)
    folder = tmp_path / "out"
    first = start_sweep(spec, folder, tmp_path / "first_tmp")
    try:
        wait_for(lambda: lock_holder(folder).get("pid") == first.pid, first)
        second = subprocess.run([sys.executable, "-m", "cosim.sweep", str(spec), "-o", str(folder), "--executor",
                                 "serial", "-q"], cwd=ROOT, capture_output=True, text=True, timeout=120)
        message = second.stderr
        assert second.returncode == 2 and "Traceback" not in message, message
        assert f"{folder} is in use by another sweep (process {first.pid} on " in message
        assert re.search(r"since \d{4}-\d\d-\d\d \d\d:\d\d:\d\d, sweeping .*slow\.toml\)", message), message
        with pytest.raises(sweep_module.SweepError, match=f"in use by another sweep \\(process {first.pid} "):
            cosim.sweep(spec, "serial", folder=folder, resume=True, progress=False)  # --resume too
        assert first.poll() is None, "the first sweep ended before the second started: the test proves nothing"
    finally:
        out, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    summary = sweep_module.open_sweep(folder).summary
    assert len(summary) == 4 and (summary.status == "ok").all()
    assert set(summary.run_id) == {r.run_id for r in sweep_module.load_spec(spec).runs()}
    lines = (folder / sweep_module.SUMMARY_FILE).read_bytes().splitlines()
    assert len(lines) == 4  # one record per run: no second writer
    assert lock_holder(folder) == {}  # released: the file names no holder
    again = cosim.sweep(spec, "serial", folder=folder, resume=True, progress=False)  # the lock is free again
    assert again.computed == []


def test_a_sweep_killed_with_kill_minus_9_leaves_no_stuck_lock(tmp_path, oscillator):
    shorter = SLOW.replace('"simulation.stop" = 6.0', '"simulation.stop" = 3.0')  # the resume runs the rest
    spec = write_spec(tmp_path / "slow.toml", oscillator, shorter)
    folder = tmp_path / "out"
    killed_tmp = tmp_path / "killed_tmp"
    proc = start_sweep(spec, folder, killed_tmp)
    summary = folder / sweep_module.SUMMARY_FILE
    wait_for(lambda: summary.is_file() and summary.read_bytes().count(b"\n") >= 1, proc)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert lock_holder(folder)["pid"] == proc.pid  # the lock file stays, naming the dead holder
    done = len(sweep_module.read_rows(folder))
    assert 1 <= done < 4
    code = sweep_module.cli.main([str(spec), "-o", str(folder), "--executor", "serial", "--resume", "-q"])
    assert code == 0
    result = sweep_module.open_sweep(folder)
    assert len(result.summary) == 4 and (result.summary.status == "ok").all()
    # what the killed sweep left in its temporary directory (FMUs it extracted, if its runs' processes did
    # not remove them) is scratch folders of processes that are gone: stale, and removed
    left = sorted(p.name for p in killed_tmp.iterdir())
    assert all(scratch.NAME.fullmatch(name) and not scratch.is_alive(int(scratch.NAME.fullmatch(name)["pid"]))
               for name in left), left
    assert {p.name for p in scratch.remove_stale(killed_tmp, older_than=0)} == set(left)
    assert not any(killed_tmp.iterdir())


def test_the_lock_is_released_on_ctrl_c_and_on_an_exception_and_refuses_within_a_process(tmp_path, oscillator):
    spec = write_spec(tmp_path / "spec.toml", oscillator, FAST.format(seed=1, stop=0.01))
    folder = tmp_path / "out"

    def interrupt(done, total, row):  # Ctrl-C after the first run
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        cosim.sweep(spec, "serial", folder=folder, progress=interrupt)
    assert len(sweep_module.read_rows(folder)) == 1
    with pytest.raises(RuntimeError, match="inside"):
        with sweep_module.store.FolderLock(folder):
            with pytest.raises(sweep_module.SweepError, match=rf"in use by another sweep \(process {os.getpid()} "):
                sweep_module.store.FolderLock(folder).__enter__()  # another session of this same process
            raise RuntimeError("inside")
    assert len(cosim.sweep(spec, "serial", folder=folder, resume=True, progress=False).summary) == 4


CHILD_OUTLIVES_HOLDER = """
import multiprocessing, os, signal, sys, time
from cosim.sweep.store import FolderLock

FolderLock(sys.argv[1]).__enter__()
child = multiprocessing.get_context("fork").Process(target=time.sleep, args=(60,))  # a run's simulation process
child.start()
print(child.pid, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_the_lock_ends_with_its_holder_not_with_a_forked_child(tmp_path):
    """Each run simulates in a forked child of the session's process, which inherits its descriptors:
    the lock must not live on in a child that outlives the holder."""
    folder = tmp_path / "out"
    folder.mkdir()
    # the child keeps the pipe open: read its pid, not to the end
    proc = subprocess.Popen([sys.executable, "-c", CHILD_OUTLIVES_HOLDER, str(folder)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    with proc.stdout:
        child = int(proc.stdout.readline())
    try:
        assert proc.wait(timeout=120) == -signal.SIGKILL
        assert scratch.is_alive(child)
        with sweep_module.store.FolderLock(folder):
            pass
    finally:
        os.kill(child, signal.SIGKILL)


# ---- run ids ------------------------------------------------------------------------------------

FAST = """
[design]
kind = "grid"
replicates = 2
seed = {seed}
[parameters]
"mass.x0" = {{ values = [0.1, 0.2] }}
[overrides]
"simulation.stop" = {stop}
"""


def run_ids(spec: Path) -> list[str]:
    return [r.run_id for r in sweep_module.load_spec(spec).runs()]


def test_run_ids_cover_the_scenario_the_overrides_and_the_seed(tmp_path, oscillator, test_fmus):
    base = run_ids(write_spec(tmp_path / "a.toml", oscillator, FAST.format(seed=1, stop=0.1)))
    assert len(set(base)) == 4 and all(re.fullmatch(r"[0-9a-f]{12}", i) for i in base)
    assert run_ids(write_spec(tmp_path / "same.toml", oscillator, FAST.format(seed=1, stop=0.1))) == base  # stable
    other_override = run_ids(write_spec(tmp_path / "b.toml", oscillator, FAST.format(seed=1, stop=0.2)))
    assert set(other_override).isdisjoint(base)
    other_seed = run_ids(write_spec(tmp_path / "c.toml", oscillator, FAST.format(seed=2, stop=0.1)))
    assert set(other_seed).isdisjoint(base)
    edited = tmp_path / "edited" / "oscillator.toml"  # the scenario's text: the spring's damping given
    edited.parent.mkdir()
    edited.write_text(oscillator.read_text().replace("[components.spring]\n", "[components.spring]\n"
                                                                              "parameters = { d = 2.0 }\n"))
    assert set(run_ids(write_spec(tmp_path / "d.toml", edited, FAST.format(seed=1, stop=0.1)))).isdisjoint(base)
    # an FMU's content: its files, not the archive's time stamps (a rebuild of the same sources)
    copy = tmp_path / "fmus" / "Mass.fmu"
    copy.parent.mkdir()

    def rezip(date_time: tuple, extra: dict):
        with zipfile.ZipFile(test_fmus["Mass"]) as source, zipfile.ZipFile(copy, "w") as target:
            for item in source.infolist():
                target.writestr(zipfile.ZipInfo(item.filename, date_time), source.read(item))
            for name, text in extra.items():
                target.writestr(name, text)

    copied = tmp_path / "copied.toml"
    copied.write_text(oscillator.read_text().replace(json.dumps(test_fmus["Mass"]), json.dumps(str(copy))))
    spec = write_spec(tmp_path / "e.toml", copied, FAST.format(seed=1, stop=0.1))
    rezip((2020, 1, 1, 0, 0, 0), {})
    first = run_ids(spec)
    rezip((2021, 6, 1, 12, 0, 0), {})
    assert run_ids(spec) == first
    rezip((2021, 6, 1, 12, 0, 0), {"documentation/note.txt": "rebuilt"})
    assert set(run_ids(spec)).isdisjoint(first)


def test_resume_refuses_a_folder_of_another_fingerprint_or_of_the_old_run_ids(tmp_path, oscillator):
    spec = write_spec(tmp_path / "a.toml", oscillator, FAST.format(seed=1, stop=0.01))
    folder = tmp_path / "out"
    assert len(cosim.sweep(spec, "serial", folder=folder, progress=False).summary) == 4
    other = write_spec(tmp_path / "b.toml", oscillator, FAST.format(seed=1, stop=0.02))
    with pytest.raises(sweep_module.SweepError, match="holds a sweep of a different scenario"):
        cosim.sweep(other, "serial", folder=folder, resume=True, progress=False)
    manifest_path = folder / sweep_module.store.MANIFEST_FILE
    manifest = json.loads(manifest_path.read_text())
    del manifest["run_ids"]  # what an earlier cosim wrote
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(sweep_module.SweepError, match="written by an earlier cosim"):
        cosim.sweep(spec, "serial", folder=folder, resume=True, progress=False)


# ---- scratch folders ----------------------------------------------------------------------------


def dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()  # exited and reaped: no process has this pid now (until one reuses it)
    return proc.pid


def make_folder(parent: Path, name: str, age_s: float) -> Path:
    path = parent / name
    path.mkdir()
    (path / "binaries").mkdir()
    (path / "binaries" / "model.so").write_bytes(b"x")
    then = time.time() - age_s
    os.utime(path, (then, then))
    return path


def test_the_first_scratch_folder_of_a_process_removes_those_of_dead_processes(tmp_path, monkeypatch):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setattr(scratch, "_cleaned_in", None)  # as in a new process
    dead = dead_pid()
    stale = make_folder(tmp, f"cosim-mass-{dead}-abcd_123", 3600)
    kept = [make_folder(tmp, f"cosim-mass-{os.getpid()}-abcd_123", 3600),  # a live process's
            make_folder(tmp, f"cosim-spring-{dead}-young123", 1),  # too young: perhaps a reused pid's
            make_folder(tmp, "cosim-mass-abcd_123", 3600),  # no pid in its name (an earlier cosim's)
            make_folder(tmp, f"other-mass-{dead}-abcd_123", 3600),  # not cosim's
            make_folder(tmp, f"cosim-mass-{dead}-abcd_123.keep", 3600)]  # not exactly the form
    target = make_folder(tmp_path, "elsewhere", 3600)
    link = tmp / f"cosim-link-{dead}-abcd_123"
    link.symlink_to(target, target_is_directory=True)  # a link is never followed
    (tmp / f"cosim-file-{dead}-abcd_123").write_text("a file, not a folder")
    made = scratch.new_dir("mass")
    assert made.parent == tmp and scratch.NAME.fullmatch(made.name) and f"-{os.getpid()}-" in made.name
    assert not stale.exists()
    assert all(path.is_dir() for path in kept) and link.is_symlink() and (target / "binaries" / "model.so").is_file()
    assert (tmp / f"cosim-file-{dead}-abcd_123").is_file()
    again = make_folder(tmp, f"cosim-mass-{dead}-efgh_456", 3600)
    second = scratch.new_dir("a-b c")  # once per process only
    assert again.is_dir() and second.name.startswith(f"cosim-a_b_c-{os.getpid()}-")
    assert scratch.NAME.fullmatch(second.name)


def test_the_folders_of_an_ended_process_are_removed_whatever_their_age(tmp_path):
    dead = dead_pid()
    young = [make_folder(tmp_path, f"cosim-{kind}-{dead}-abcd_123", 0) for kind in ("mass", "run")]
    others = [make_folder(tmp_path, f"cosim-mass-{dead + 1}-abcd_123", 0),  # another pid's
              make_folder(tmp_path, f"x-{dead}-abcd_123", 0)]
    assert sorted(scratch.remove_dirs_of(dead, tmp_path)) == sorted(young)
    assert not any(path.exists() for path in young) and all(path.is_dir() for path in others)


def test_a_process_that_may_not_be_signalled_is_alive(monkeypatch):
    def refuse(pid, sig):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "kill", refuse)
    assert scratch.is_alive(12345)
    monkeypatch.undo()
    assert not scratch.is_alive(dead_pid()) and scratch.is_alive(os.getpid())
