"""Benchmarks of the cosim master (run: `.venv/bin/python benchmarks/bench.py`).

Writes benchmarks/RESULTS.md (tables, every target met or missed, and why a target is missed, the text
computed from the numbers) and benchmarks/results.json. Every ratio compares commands measured in the
same run, alternating, with the median of REPEATS repeats each (BENCH_REPEATS, default 5), because this
machine is shared and noisy. Wall times exclude loading the FMUs (extraction, instantiation) on every
side: they time the simulation loop.

    .venv/bin/python benchmarks/bench.py                      # every section
    .venv/bin/python benchmarks/bench.py --only chain --quick # one section (or several: chain,closed)
    .venv/bin/python benchmarks/bench.py --only chain --out /tmp/x.md --json /tmp/x.json --no-merge
    .venv/bin/python benchmarks/bench.py --render             # RESULTS.md from results.json, measuring nothing

Sections (--only takes their names, comma-separated; a run of some sections merges them into the last
results.json unless --no-merge, so that RESULTS.md stays whole):
- chain: the cheap chain, N = 1, 5, 10 instances of the benchmark model Gain (benchmarks/models/gain/,
  y = k u, no states, built by cosim.fmu_build), y of one into u of the next, 10 s at 1 ms, Jacobi:
  our master (simulation.kernel "python" and "compiled"; no recording, and recording every output),
  libcosim (libcosimpy), Ecos (ecospy) and a native C loop (chain_loop.c) with the same FMI calls,
  each run in a fresh process pinned to one core (taskset -c BENCH_CORE, default 1), the contenders
  alternating; microseconds per FMU-step and the ratios ours / Ecos and ours / libcosim per N;
- closed: the closed loop with the RLS-impedance controller (the full-operation scenario) recording
  every variable, each run a fresh pinned process: wall time, real-time factor, microseconds per macro
  step and their split into FMU calls, controller and recording (timers around each call in a separate
  instrumented run, python kernel; the split is applied to the uninstrumented time);
- sweep: runs per minute of a sweep of the full operation (BENCH_SWEEP_FULL_RUNS runs, default 40, over
  the insulation thickness, a process pool of 2 workers), and where a run's time goes;
- openloop: the open-loop chain of the three plant FMUs (constant voltage, 13 s at 1 ms, Jacobi): our
  master against libcosim and a plain loop over FMPy's convenience setReal/doStep/getReal (in-process);
- onefmu: one FMU (GearTrain) stepped by our slave against a native C loop over the same binary;
- cable: the CablePlant FMU's own cost per macro step, the ring (this checkout) against the version before
  it (built from git at BEFORE_RING), both fed the full operation's blade position, speed, head rotation
  and pull as the ring's run had them (the earlier FMU has no pull: it strips while it rotates), in fresh
  pinned processes, alternating: the FMI calls a macro step makes (doStep, the inputs' set, five output
  evaluations as the gear-cable loop's passes ask) timed apart from the Python around them; and the closed
  loop of the full operation timed the same way with the scenario as it is and without its release
  condition (a delay instead: what the master's per-step condition check costs);
- memory: peak memory of a 13 s run recording every variable and of a 1000-run sweep summary;
- sweeps: throughput of the default scenario (2 s) with 1 and 2 local workers and a Dask LocalCluster.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cosim  # noqa: E402
from bench_report import KERNELS, N_STEPS, OURS_CHAIN, SECTIONS, STEP, STOP, render  # noqa: E402
from cosim.fmu_build import ensure_built  # noqa: E402

REPEATS = int(os.environ.get("BENCH_REPEATS", "5"))
OPEN_LOOP = ROOT / "scenarios" / "open_loop.toml"
FULL_OPERATION = ROOT / "scenarios" / "full_operation.toml"
CONNECTIONS = [("motor", "tau", "gear", "tau"), ("gear", "w", "motor", "w"), ("gear", "x", "cable", "x"),
               ("gear", "v", "cable", "v"), ("cable", "f", "gear", "f")]


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem = "unknown"
    try:
        kb = int(next(l for l in Path("/proc/meminfo").read_text().splitlines() if l.startswith("MemTotal")).split()[1])
        mem = f"{kb / 2**20:.1f} GiB"
    except (OSError, StopIteration, ValueError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory": mem, "python": platform.python_version(),
            "platform": platform.platform(), "numpy": np.__version__}


# ---- the open-loop chain ---------------------------------------------------------------------------

def ours_open_loop(record: str) -> float:
    overrides = {"simulation.stop": STOP, "simulation.algorithm": "jacobi"}
    if record == "one":
        overrides["record.variables"] = ["cable.f"]
    return cosim.run(OPEN_LOOP, overrides, write_files=False).wall_time


def libcosim_open_loop(paths) -> float:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)  # its debug lines would be timed too

    execution = CosimExecution.from_step_size(step_size=int(round(STEP * 1e9)))
    index, refs = {}, {}
    for name, path in paths.items():
        index[name] = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name=name))
        refs[name] = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
                      for v in execution.slave_variables(index[name])}
    for src, out, dst, inp in CONNECTIONS:
        execution.connect_real_variables(index[src], refs[src][out], index[dst], refs[dst][inp])
    execution.real_initial_value(index["motor"], refs["motor"]["u"], 2.0)
    started = time.perf_counter()
    assert execution.simulate_until(int(round(STOP * 1e9)))
    return time.perf_counter() - started


def fmpy_plain_open_loop(paths) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves, vr, dirs = {}, {}, []
    for name, path in paths.items():
        md = read_model_description(str(path))
        unzipdir = extract(str(path))
        dirs.append(unzipdir)
        slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                          instanceName=name)
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slaves[name] = slave
        vr[name] = {v.name: v.valueReference for v in md.modelVariables}
    slaves["motor"].setReal([vr["motor"]["u"]], [2.0])
    started = time.perf_counter()
    for k in range(N_STEPS):
        values = {(src, out): slaves[src].getReal([vr[src][out]])[0] for src, out, _, _ in CONNECTIONS}
        for src, out, dst, inp in CONNECTIONS:
            slaves[dst].setReal([vr[dst][inp]], [values[(src, out)]])
        for slave in slaves.values():
            slave.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)
    elapsed = time.perf_counter() - started
    for slave in slaves.values():
        slave.terminate()
        slave.freeInstance()
    for d in dirs:
        shutil.rmtree(d, ignore_errors=True)
    return elapsed


# ---- the closed loop -----------------------------------------------------------------------------

class Timers:
    """Nanoseconds spent in wrapped calls, by bucket; what a run spends outside them is the master's."""

    def __init__(self, *buckets: str):
        self.spent = {bucket: 0 for bucket in buckets}

    def wrap(self, fn, bucket: str):
        spent, clock = self.spent, time.perf_counter_ns

        def wrapper(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[bucket] += clock() - t0
        return wrapper

    def shares_of(self, execution) -> dict:
        """Run the execution (closed after); each bucket's share of its time, the rest "master"."""
        started = time.perf_counter_ns()
        try:
            execution.run()
        finally:
            execution.close()
        total = time.perf_counter_ns() - started
        shares = {k: v / total for k, v in self.spent.items()}
        shares["master"] = 1.0 - sum(shares.values())
        return shares


def closed_loop_split(overrides: dict | None = None) -> dict:
    """Shares of the step time (timers around every component call) of the full operation with
    `overrides`. The timers wrap the components' methods before the Execution binds them (its step
    plans keep the bound methods they were given), and the record chunk's add and flush after."""
    from cosim.blocks import PythonBlock
    from cosim.master import Execution
    from cosim.runner import instantiate, structure_of

    structure = structure_of(FULL_OPERATION, overrides)
    components = instantiate(structure)
    timers = Timers("fmu", "controller", "recording")
    for comp in components.values():
        kind = "controller" if isinstance(comp, PythonBlock) else "fmu"
        for method in ("do_step", "read_outputs", "evaluate", "set_value", "save_state", "restore_state"):
            if hasattr(comp, method):
                setattr(comp, method, timers.wrap(getattr(comp, method), kind))
        comp.record = timers.wrap(comp.record, "recording")
    execution = Execution(structure, components)
    execution.chunk.add = timers.wrap(execution.chunk.add, "recording")
    execution.chunk.flush = timers.wrap(execution.chunk.flush, "recording")
    return timers.shares_of(execution)


def closed_loop_split_compiled(overrides: dict | None = None) -> dict:
    """Shares of the step time of the full operation with the compiled kernel: timers around its C
    calls (the FMUs' calls, the loop's solution, the exchange: one share, the C side cannot be split
    from Python), around the Python calls it returns for (the blocks; a loop handed to Python), and
    around the record chunk's flushes to the sink; the rest is the master's Python."""
    from cosim.master import Execution
    from cosim.runner import instantiate, structure_of

    structure = structure_of(FULL_OPERATION, {**(overrides or {}), "simulation.kernel": "compiled"})
    execution = Execution(structure, instantiate(structure))
    kernel = execution._kernel
    timers = Timers("kernel", "blocks", "recording")
    kernel._run_steps = timers.wrap(kernel._run_steps, "kernel")
    kernel._python = {index: timers.wrap(call, "blocks") for index, call in kernel._python.items()}
    execution.chunk.flush = timers.wrap(execution.chunk.flush, "recording")
    return timers.shares_of(execution)


# ---- one FMU against a native loop --------------------------------------------------------------

def native_loop_us(gear_fmu: Path, workdir: Path) -> float:
    from fmpy import extract, read_model_description
    import fmpy

    md = read_model_description(str(gear_fmu))
    unzipdir = Path(extract(str(gear_fmu), str(workdir / "gear")))
    binary = next((unzipdir / "binaries").rglob("GearTrain.*"))
    exe = workdir / "native_loop"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.check_call(["cc", "-O2", "-std=c99", f"-I{include}", str(ROOT / "benchmarks" / "native_loop.c"),
                           "-o", str(exe), "-ldl"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(exe), str(binary), md.guid, str(N_STEPS), repr(STEP), str(vr["tau"]), "0.01", str(vr["f"]), "30.0",
            "--", str(vr["w"]), str(vr["phi"]), str(vr["x"]), str(vr["v"])]
    return float(subprocess.check_output(args, text=True).strip())


def ours_one_fmu_us(gear_fmu: Path) -> float:
    from cosim.descriptions import read_fmu
    from cosim.slaves import FMUSlave

    slave = FMUSlave("gear", read_fmu(gear_fmu))
    out = np.zeros(4)
    slave.bind(["tau", "f"], ["w", "phi", "x", "v"], out, [], np.zeros(0))
    slave.input_values[:] = (0.01, 30.0)
    slave.initialize(0.0, STOP, {})
    do_step, read = slave.do_step, slave.read_outputs
    started = time.perf_counter()
    for k in range(N_STEPS):
        do_step(k * STEP, STEP)  # sets the inputs, steps
        read()
    elapsed = time.perf_counter() - started
    slave.close()
    return 1e6 * elapsed / N_STEPS


# ---- memory ----------------------------------------------------------------------------------------

def peak_memory_mib(code: str) -> float:
    """ru_maxrss of a fresh interpreter running `code` after importing cosim."""
    script = ("import resource, cosim\n" + code +
              "\nprint(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")
    out = subprocess.check_output([sys.executable, "-c", script], text=True, cwd=ROOT)
    return int(out.strip().splitlines()[-1]) / 1024.0


# ---- sweeps ----------------------------------------------------------------------------------------

SWEEP_RUNS = int(os.environ.get("BENCH_SWEEP_RUNS", "120"))


def sweep_spec(n: int, stop: float = 2.0) -> dict:
    """n runs of the default scenario (a position feed, 2 s) over the insulation thickness."""
    return {"scenario": str(ROOT / "scenarios" / "default.toml"),
            "design": {"kind": "random", "n": n, "seed": 1},
            "parameters": {"cable.insulation_thickness": {"min": 2.5e-3, "max": 3.4e-3}},
            "overrides": {"simulation.stop": stop}}


def sweep_throughput() -> dict:
    """Runs per minute of one sweep per executor, wall time including worker start-up."""
    from cosim.sweep import sweep

    executors = {"serial (in-process)": ("serial", None), "process pool, 1 worker": ("pool", 1),
                 "process pool, 2 workers": ("pool", 2), "Dask LocalCluster, 2 workers": ("dask", 2)}
    rates = {}
    for label, (kind, workers) in executors.items():
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            result = sweep(sweep_spec(SWEEP_RUNS), executor=kind, workers=workers, folder=Path(tmp) / "s",
                           progress=False)
            elapsed = time.perf_counter() - started
            assert (result.summary.status == "ok").all()
        rates[label] = 60.0 * SWEEP_RUNS / elapsed
    one, two = rates["process pool, 1 worker"], rates["process pool, 2 workers"]
    return {"runs": SWEEP_RUNS, "runs_per_minute": rates, "scaling_2_workers": two / one,
            "dask_vs_pool_slowdown_pct": 100.0 * (1.0 - rates["Dask LocalCluster, 2 workers"] / two),
            "dask_start_close_s": dask_start_close_s()}


def dask_start_close_s() -> float:
    """[s] what a sweep's LocalCluster of 2 workers costs to start and close, no run on it: the fixed part of
    Dask's extra time."""
    from cosim.sweep import executors

    started = time.perf_counter()
    backend, _ = executors.dask(None, 2)
    backend.close(False)
    return time.perf_counter() - started


# ---- pinned workers: each measurement a fresh interpreter on one core -----------------------------

CORE = int(os.environ.get("BENCH_CORE", "1"))
BENCH_MODELS = ROOT / "benchmarks" / "models"  # the benchmark model set (Gain), built by cosim.fmu_build


def pinned(task: dict) -> dict:
    """Run `task` (a contender's measurement) in a fresh interpreter pinned to CORE; its JSON answer."""
    out = subprocess.run(["taskset", "-c", str(CORE), sys.executable, str(Path(__file__).resolve()), "--worker",
                          json.dumps(task)], cwd=ROOT, text=True, capture_output=True)
    lines = out.stdout.strip().splitlines()
    if out.returncode != 0 or not lines:
        return {"error": f"exit {out.returncode}: {(out.stderr or out.stdout).strip()[-600:]}"}
    return json.loads(lines[-1])


def with_kernel(kernel: str | None, overrides: dict) -> dict:
    """`overrides` with simulation.kernel = kernel (None: cosim's default, "auto")."""
    return overrides if kernel is None else {**overrides, "simulation.kernel": kernel}


def run_or_unavailable(scenario, overrides: dict):
    """cosim.run, or {"unavailable": why} when the compiled kernel cannot be built on this machine."""
    from cosim.step_kernel import KernelUnavailable

    try:
        return cosim.run(scenario, overrides, write_files=False)
    except KernelUnavailable as exc:
        return {"unavailable": str(exc)}


# ---- the cheap chain ---------------------------------------------------------------------------------

CHAIN_N = (1, 5, 10)
CHAIN_STOP, CHAIN_STEP = 10.0, 1e-3
CHAIN_STEPS = int(round(CHAIN_STOP / CHAIN_STEP))
# contender -> its task (without n); the cosim rows name the kernel, a None kernel is cosim's default
CHAIN_CONTENDERS = {
    "ours, python kernel (no recording)": {"kind": "cosim", "kernel": "python", "record": "none"},
    "ours, compiled kernel (no recording)": {"kind": "cosim", "kernel": "compiled", "record": "none"},
    "ours, python kernel (recording every output)": {"kind": "cosim", "kernel": "python", "record": "outputs"},
    "ours, python kernel, delayed feed-through (no recording)": {"kind": "cosim", "kernel": "python",
                                                                 "record": "none", "feedthrough": "delayed"},
    "libcosim (libcosimpy)": {"kind": "libcosim"},
    "Ecos (ecospy)": {"kind": "ecos"},
    "native C loop (chain_loop.c)": {"kind": "native"},
}


def chain_fmu() -> Path:
    return ensure_built(["Gain"], source_dir=BENCH_MODELS)[0]


def chain_scenario(fmu: Path, n: int, record: str = "none", feedthrough: str | None = None) -> dict:
    """n instances of the Gain FMU, y of f{i} into u of f{i+1} (f0's u keeps its start value 1.0)."""
    simulation = {"stop": CHAIN_STOP, "step": CHAIN_STEP, "algorithm": "jacobi"}
    if feedthrough:
        simulation["feedthrough"] = feedthrough
    return {"title": f"cheap chain of {n} Gain FMUs",
            "connections": [f"f{i}.y -> f{i + 1}.u" for i in range(n - 1)],
            "simulation": simulation,
            "components": {f"f{i}": {"fmu": str(fmu)} for i in range(n)},
            "record": {"variables": [] if record == "none" else ["*.y"]}}


def chain_cosim(task: dict) -> dict:
    """cosim.run's wall_time: perf_counter around Execution.run (the initialization of the instantiated
    FMUs, the macro steps, the recording into memory); loading, instantiation and the frame are outside."""
    scenario = chain_scenario(Path(task["fmu"]), task["n"], task["record"], task.get("feedthrough"))
    result = run_or_unavailable(scenario, with_kernel(task["kernel"], {}))
    if isinstance(result, dict):
        return result
    out = {"seconds": result.wall_time, "note": f"kernel: {result.kernel}"}
    if task["record"] != "none":
        out["last"] = float(result.frame[f"f{task['n'] - 1}.y"].iloc[-1])
    return out


def chain_libcosim(task: dict) -> dict:
    """perf_counter around simulate_until (libcosim initializes the instantiated slaves at its first call)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)  # its debug lines would be timed too
    execution = CosimExecution.from_step_size(step_size=int(round(CHAIN_STEP * 1e9)))
    index = [execution.add_local_slave(CosimLocalSlave(fmu_path=task["fmu"], instance_name=f"f{i}"))
             for i in range(task["n"])]
    refs = {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
            for v in execution.slave_variables(index[0])}
    for i in range(task["n"] - 1):
        execution.connect_real_variables(index[i], refs["y"], index[i + 1], refs["u"])
    started = time.perf_counter()
    assert execution.simulate_until(int(round(CHAIN_STOP * 1e9)))
    elapsed = time.perf_counter() - started
    return {"seconds": elapsed}


def chain_ecos(task: dict) -> dict:
    """perf_counter around init and step(CHAIN_STEPS) (the structure's models are loaded and instantiated
    when the EcosSimulation is made, before)."""
    from ecospy import EcosSimulation, EcosSimulationStructure

    structure = EcosSimulationStructure()
    for i in range(task["n"]):
        structure.add_model(f"f{i}", task["fmu"])
    for i in range(task["n"] - 1):
        structure.make_real_connection(f"f{i}::y", f"f{i + 1}::u")
    simulation = EcosSimulation(CHAIN_STEP, structure=structure)
    try:
        started = time.perf_counter()
        assert simulation.init(0.0)
        simulation.step(CHAIN_STEPS)
        elapsed = time.perf_counter() - started
        out = {"seconds": elapsed, "last": simulation.get_real(f"f{task['n'] - 1}::y")}
        simulation.terminate()
    finally:
        simulation.free()
    return out


def build_chain_loop(fmu: Path, workdir: Path) -> dict:
    """Compile chain_loop.c and extract the FMU's binary: the native contender's command."""
    from fmpy import extract, read_model_description
    import fmpy

    md = read_model_description(str(fmu))
    unzipdir = Path(extract(str(fmu), str(workdir / "gain")))
    binary = next((unzipdir / "binaries").rglob(f"{md.coSimulation.modelIdentifier}.*"))
    exe = workdir / "chain_loop"
    include = Path(fmpy.__file__).parent / "c-code"
    subprocess.check_call(["cc", "-O2", "-std=c99", "-Wall", f"-I{include}",
                           str(ROOT / "benchmarks" / "chain_loop.c"), "-o", str(exe), "-ldl"])
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return {"exe": str(exe), "binary": str(binary), "guid": md.guid, "vr_in": vr["u"], "vr_out": vr["y"]}


def chain_native(native: dict, n: int) -> dict:
    """clock_gettime(CLOCK_MONOTONIC) in C around the step loop alone (chain_loop.c)."""
    args = ["taskset", "-c", str(CORE), native["exe"], native["binary"], native["guid"], str(n), str(CHAIN_STEPS),
            repr(CHAIN_STEP), str(native["vr_in"]), str(native["vr_out"]), "1.0"]
    us, last = subprocess.check_output(args, text=True).split()
    return {"seconds": float(us) * n * CHAIN_STEPS * 1e-6, "last": float(last)}


CHAIN_TIMING = {
    "cosim": chain_cosim.__doc__, "libcosim": chain_libcosim.__doc__, "ecos": chain_ecos.__doc__,
    "native": chain_native.__doc__,
}


def chain_section() -> dict:
    fmu = chain_fmu()
    times = {name: {str(n): [] for n in CHAIN_N} for name in CHAIN_CONTENDERS}
    notes: dict[str, str] = {}
    unavailable: dict[str, str] = {}
    errors: dict[str, str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        native = build_chain_loop(fmu, Path(tmp))
        for repeat in range(REPEATS):
            print(f"  chain repeat {repeat + 1}/{REPEATS}", file=sys.stderr)
            for n in CHAIN_N:
                for name, task in CHAIN_CONTENDERS.items():
                    if name in unavailable:
                        continue
                    if task["kind"] == "native":
                        out = chain_native(native, n)
                    else:
                        out = pinned({**task, "section": "chain", "n": n, "fmu": str(fmu)})
                    if "unavailable" in out:
                        unavailable[name] = out["unavailable"]
                        continue
                    if "error" in out:
                        errors[f"{name}, N = {n}"] = out["error"]
                        continue
                    if "last" in out and abs(out["last"] - 1.0) > 1e-12:  # gain 1, input 1: every y is 1
                        errors[f"{name}, N = {n}"] = f"the chain's last output is {out['last']!r}, not 1.0"
                    if "note" in out:
                        notes[name] = out["note"]
                    times[name][str(n)].append(out["seconds"])
    us = {name: {n: (1e6 * statistics.median(v) / (int(n) * CHAIN_STEPS) if v else None) for n, v in per_n.items()}
          for name, per_n in times.items()}
    ratios = {}
    for kernel, name in OURS_CHAIN.items():
        for other, key in (("Ecos (ecospy)", "ecos"), ("libcosim (libcosimpy)", "libcosim"),
                           ("native C loop (chain_loop.c)", "native")):
            ratios[f"{kernel}/{key}"] = {n: (us[name][n] / us[other][n] if us[name][n] and us[other][n] else None)
                                         for n in us[name]}
    return {"fmu": "Gain (benchmarks/models/gain: y = k u, no states)", "n": list(CHAIN_N), "steps": CHAIN_STEPS,
            "stop_s": CHAIN_STOP, "step_s": CHAIN_STEP, "core": CORE, "repeats": REPEATS,
            "us_per_fmu_step": us, "all_s": times, "ratios": ratios, "notes": notes, "unavailable": unavailable,
            "errors": errors, "timing": CHAIN_TIMING}


# ---- the closed loop, full recording -------------------------------------------------------------

FULL_RECORDING = {"record.variables": ["*"]}


def closed_cosim(task: dict) -> dict:
    result = run_or_unavailable(FULL_OPERATION, with_kernel(task["kernel"], dict(FULL_RECORDING)))
    if isinstance(result, dict):
        return result
    return {"seconds": result.wall_time, "columns": int(result.frame.shape[1]),
            "simulated_s": float(result.simulated_time), "note": f"kernel: {result.kernel}"}


def closed_split_task(task: dict) -> dict:
    if task.get("kernel") == "compiled":
        return {"shares": closed_loop_split_compiled(dict(FULL_RECORDING))}
    return {"shares": closed_loop_split(with_kernel("python", dict(FULL_RECORDING)))}


def closed_section() -> dict:
    times = {kernel: [] for kernel in KERNELS}
    notes, unavailable, errors, columns = {}, {}, {}, None
    for repeat in range(REPEATS):
        print(f"  closed loop repeat {repeat + 1}/{REPEATS}", file=sys.stderr)
        for kernel in KERNELS:
            if kernel in unavailable:
                continue
            out = pinned({"section": "closed", "kernel": kernel})
            if "unavailable" in out:
                unavailable[kernel] = out["unavailable"]
            elif "error" in out:
                errors[kernel] = out["error"]
            else:
                times[kernel].append(out["seconds"])
                columns = out["columns"]
                if "note" in out:
                    notes[kernel] = out["note"]
    rows = {}
    for kernel, v in times.items():
        if v:
            wall = statistics.median(v)
            rows[kernel] = {"wall_s": wall, "real_time_factor": STOP / wall, "us_per_step": 1e6 * wall / N_STEPS}
    out = {"recorded_columns": columns, "kernels": rows, "all_s": times, "notes": notes, "unavailable": unavailable,
           "errors": errors, "core": CORE, "repeats": REPEATS, "split_us_per_step": {}}
    for kernel in rows:  # each kernel's shares from an instrumented run, applied to its median
        split = pinned({"section": "closed_split", "kernel": kernel})
        if "shares" in split:
            out["split_us_per_step"][kernel] = {k: rows[kernel]["us_per_step"] * v for k, v in split["shares"].items()}
        elif "error" in split:
            errors[f"split, {kernel}"] = split["error"]
    return out


# ---- the sweep of the full operation ---------------------------------------------------------------

SWEEP_FULL_RUNS = int(os.environ.get("BENCH_SWEEP_FULL_RUNS", "40"))
SWEEP_FULL_WORKERS = 2


def sweep_full_spec(n: int) -> dict:
    """n runs of the full operation (13 s, its default recording) over the cable's insulation thickness."""
    return {"scenario": str(FULL_OPERATION), "design": {"kind": "random", "n": n, "seed": 1},
            "parameters": {"cable.insulation_thickness": {"min": 3.2e-3, "max": 3.4e-3}}}


def sweep_full_section() -> dict:
    """Runs per minute of one sweep of the full operation on a pool of 2 workers (wall time from the call
    to its return: starting the workers, every run in its child process, the summary and the frames
    written); the mean task time of a run in its worker (the child, the run, its analysis, its frame);
    and the simulation alone (the median wall_time of REPEATS pinned runs with the default recording)."""
    from cosim.sweep import sweep

    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        result = sweep(sweep_full_spec(SWEEP_FULL_RUNS), executor="pool", workers=SWEEP_FULL_WORKERS,
                       folder=Path(tmp) / "s", progress=False)
        elapsed = time.perf_counter() - started
        summary = result.summary
    ok = int((summary.status == "ok").sum())
    simulated = []
    for _ in range(REPEATS):
        out = pinned({"section": "sweep_run"})
        if "seconds" in out:
            simulated.append(out["seconds"])
    return {"runs": SWEEP_FULL_RUNS, "ok": ok, "workers": SWEEP_FULL_WORKERS, "elapsed_s": elapsed,
            "runs_per_minute": 60.0 * SWEEP_FULL_RUNS / elapsed,
            "task_mean_s": float(summary.wall_time_s.mean()),
            "simulation_s": statistics.median(simulated) if simulated else None, "cores": os.cpu_count()}


def sweep_run_task(task: dict) -> dict:
    return {"seconds": cosim.run(FULL_OPERATION, write_files=False).wall_time}


# ---- the cable FMU before and after the ring ---------------------------------------------------------

BEFORE_RING = "6c7213f"  # the last commit of the cable as one angle (README: "The ring")
CABLE_PASSES = 5  # output evaluations per macro step: the gear-cable loop's passes (README, Benchmarks)


def cable_inputs() -> dict:
    """What the ring's cable received in the full operation, row k held over step k: x, v, the head's
    rotation speed (from its angle) and the pull."""
    frame = cosim.run(FULL_OPERATION, {"record.variables": ["cable.x", "cable.v", "cable.blade_angle",
                                                            "cable.strip_state"]}, write_files=False).frame
    angle = frame["cable.blade_angle"].to_numpy()
    rotation = np.append(np.diff(angle) / (2 * np.pi * STEP), 0.0)
    pulling = np.append(frame["cable.strip_state"].to_numpy()[1:] > 0, True)
    return {"x": frame["cable.x"].to_numpy().tolist(), "v": frame["cable.v"].to_numpy().tolist(),
            "rotation": rotation.tolist(), "pulling": pulling.astype(float).tolist()}


def checkout_before_ring(workdir: Path) -> Path:
    """The whole project as it was at BEFORE_RING (git archive), its FMUs built by its own cosim."""
    tree = workdir / "before_ring"
    tree.mkdir()
    archive = subprocess.run(["git", "archive", BEFORE_RING], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
    subprocess.run([sys.executable, "-c", "from cosim.fmu_build import ensure_built; ensure_built()"], cwd=tree,
                   env={**os.environ, "PYTHONPATH": str(tree)}, check=True, capture_output=True)
    return tree


LOOP_BEFORE = """import json, sys, cosim
cosim.run("scenarios/full_operation.toml", write_files=False)
print(json.dumps({"seconds": cosim.run("scenarios/full_operation.toml", write_files=False).wall_time}))"""


def loop_before_ring(tree: Path) -> dict:
    """[s] the closed loop of the full operation as the project had it at BEFORE_RING (its own scenario, its
    own cosim), in a fresh process pinned to CORE."""
    out = subprocess.run(["taskset", "-c", str(CORE), sys.executable, "-c", LOOP_BEFORE], cwd=tree, text=True,
                         capture_output=True, env={**os.environ, "PYTHONPATH": str(tree)})
    lines = out.stdout.strip().splitlines()
    if out.returncode != 0 or not lines:
        return {"error": f"exit {out.returncode}: {(out.stderr or out.stdout).strip()[-600:]}"}
    return json.loads(lines[-1])


def cable_fmu_task(task: dict) -> dict:
    """[us] per macro step of one cable FMU fed the recorded inputs: the FMI calls alone, timed."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    inputs = json.loads(Path(task["inputs"]).read_text())
    unzipped = extract(task["fmu"], tempfile.mkdtemp(prefix="bench-cable-"))
    md = read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="CablePlant", instanceName="cable")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    ring = "stripping" in vr
    clock, spent = time.perf_counter_ns, 0
    x_v, f = [vr["x"], vr["v"]], [vr["f"]]
    for k in range(len(inputs["x"]) - 1):
        t0 = clock()
        slave.setReal([vr["rotation_speed"]], [inputs["rotation"][k]])
        if ring:
            slave.setBoolean([vr["stripping"]], [inputs["pulling"][k] > 0.5])
        slave.setReal(x_v, [inputs["x"][k], inputs["v"][k]])
        for _ in range(CABLE_PASSES):
            slave.getReal(f)
        slave.doStep(k * STEP, STEP)
        spent += clock() - t0
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return {"us_per_step": spent / 1e3 / (len(inputs["x"]) - 1)}


def cable_loop_task(task: dict) -> dict:
    """[s] the closed loop of the full operation (its default recording), the release as the scenario has
    it or, with task["delayed_release"], 4.6 s after the hold instead of on the cable's strip_state."""
    if not task.get("delayed_release"):
        return {"seconds": cosim.run(FULL_OPERATION, write_files=False).wall_time}
    folder = Path(tempfile.mkdtemp(prefix="bench-release-"))  # (the scenario names its FMUs by model name)
    try:
        scenario = folder / "full_operation.toml"
        scenario.write_text(FULL_OPERATION.read_text().replace('when = "cable.strip_state >= 2"',
                                                               'when = "controller.phase >= 2"\ndelay = 4.6'))
        return {"seconds": cosim.run(scenario, write_files=False).wall_time}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def cable_section() -> dict:
    workdir = Path(tempfile.mkdtemp(prefix="bench-cable-"))
    try:
        try:
            tree = checkout_before_ring(workdir)
            before = next((tree / "fmus").glob("CablePlant.fmu"))
        except (subprocess.CalledProcessError, OSError, StopIteration) as exc:
            return {"unavailable": f"the project before the ring could not be checked out and built from git "
                                   f"{BEFORE_RING}: {exc}"}
        (ring,) = ensure_built(["CablePlant"])
        inputs = workdir / "inputs.json"
        inputs.write_text(json.dumps(cable_inputs()))
        fmu_us = {"before the ring": [], "the ring": []}
        loop_s = {"before the ring": [], "as the scenario has it": [], "release by a delay": []}
        for repeat in range(REPEATS):
            print(f"  cable repeat {repeat + 1}/{REPEATS}", file=sys.stderr)
            for name, path in (("before the ring", before), ("the ring", ring)):
                out = pinned({"section": "cable_fmu", "fmu": str(path), "inputs": str(inputs)})
                if "error" in out:
                    return {"error": out["error"]}
                fmu_us[name].append(out["us_per_step"])
            for name, delayed in (("before the ring", None), ("as the scenario has it", False),
                                  ("release by a delay", True)):
                out = loop_before_ring(tree) if delayed is None else pinned({"section": "cable_loop",
                                                                             "delayed_release": delayed})
                if "error" in out:
                    return {"error": out["error"]}
                loop_s[name].append(out["seconds"])
        fmu = {k: statistics.median(v) for k, v in fmu_us.items()}
        loop = {k: statistics.median(v) for k, v in loop_s.items()}
        return {"fmu_us_per_step": fmu, "fmu_all_us": fmu_us, "ratio": fmu["the ring"] / fmu["before the ring"],
                "closed_loop_s": loop, "closed_loop_all_s": loop_s, "before_ring_commit": BEFORE_RING,
                "loop_ratio": loop["as the scenario has it"] / loop["before the ring"],
                "loop_ratio_delayed_release": loop["release by a delay"] / loop["before the ring"],
                "passes": CABLE_PASSES, "core": CORE, "repeats": REPEATS}
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


WORKER_TASKS = {"chain": lambda t: {"cosim": chain_cosim, "libcosim": chain_libcosim, "ecos": chain_ecos}[t["kind"]](t),
                "closed": closed_cosim, "closed_split": closed_split_task, "sweep_run": sweep_run_task,
                "cable_fmu": cable_fmu_task, "cable_loop": cable_loop_task}


# ---- the older sections ------------------------------------------------------------------------------

def open_loop_section(paths) -> dict:
    variants = {
        "ours (Jacobi, recording cable.f)": lambda: ours_open_loop("one"),
        "ours (Jacobi, recording every input and output)": lambda: ours_open_loop("all"),
        "libcosim (libcosimpy)": lambda: libcosim_open_loop(paths),
        "FMPy convenience loop": lambda: fmpy_plain_open_loop(paths),
    }
    times = {name: [] for name in variants}
    for _ in range(REPEATS):
        for name, fn in variants.items():
            times[name].append(fn())
    medians = {name: statistics.median(v) for name, v in times.items()}
    ours = medians["ours (Jacobi, recording cable.f)"]
    return {"median_s": medians, "all_s": times, "ratio_ours_to_libcosim": ours / medians["libcosim (libcosimpy)"],
            "ratio_ours_to_fmpy": ours / medians["FMPy convenience loop"]}


def one_fmu_section(paths) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        native, python_side = [], []
        for _ in range(REPEATS):
            native.append(native_loop_us(paths["gear"], Path(tmp)))
            python_side.append(ours_one_fmu_us(paths["gear"]))
            shutil.rmtree(Path(tmp) / "gear", ignore_errors=True)
    out = {"native_us_per_step": statistics.median(native), "ours_us_per_step": statistics.median(python_side)}
    out["ratio"] = out["ours_us_per_step"] / out["native_us_per_step"]
    return out


def memory_section() -> dict:
    return {
        "interpreter with cosim imported": peak_memory_mib("pass"),
        "13 s full operation recording every variable": peak_memory_mib(
            "r = cosim.run('scenarios/full_operation.toml', {'record.variables': ['*']}, write_files=False)\n"
            "print(r.frame.shape)"),
        "1000-run sweep summary (runs of 0.05 s, pool of 2)": peak_memory_mib(
            "import sys, tempfile\n"
            f"sys.path.insert(0, {str(ROOT / 'benchmarks')!r})\n"
            "from bench import sweep_spec\n"
            "from cosim.sweep import sweep\n"
            "with tempfile.TemporaryDirectory() as tmp:\n"
            "    s = sweep(sweep_spec(1000, stop=0.05), executor='pool', workers=2, folder=tmp, progress=False).summary\n"
            "    print(s.shape)"),
    }


RESULT_KEYS = {"chain": "chain", "closed": "closed_loop_full_recording", "sweep": "sweep_full_operation",
               "openloop": "open_loop", "onefmu": "one_fmu", "memory": "memory_mib", "sweeps": "sweep",
               "cable": "cable_ring"}


def main(argv=None) -> int:
    global REPEATS, SWEEP_RUNS, SWEEP_FULL_RUNS
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help=f"comma-separated sections of {', '.join(SECTIONS)} (default: all)")
    parser.add_argument("--quick", action="store_true",
                        help="3 repeats (unless BENCH_REPEATS is set) and shorter sweeps (12 runs)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "RESULTS.md", help="the Markdown written")
    parser.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results.json", help="the JSON written")
    parser.add_argument("--no-merge", action="store_true",
                        help="with --only: do not merge into the last results (the JSON at --json)")
    parser.add_argument("--render", action="store_true", help="write --out from --json, measuring nothing")
    args = parser.parse_args(argv)
    if args.render:
        args.out.write_text(render(json.loads(args.json.read_text())))
        return 0
    only = SECTIONS if not args.only else tuple(x.strip() for x in args.only.split(",") if x.strip())
    unknown = [x for x in only if x not in SECTIONS]
    if unknown:
        parser.error(f"unknown section(s) {unknown}; the sections are {list(SECTIONS)}")
    if args.quick:
        if "BENCH_REPEATS" not in os.environ:
            REPEATS = 3
        if "BENCH_SWEEP_RUNS" not in os.environ:
            SWEEP_RUNS = 12
        if "BENCH_SWEEP_FULL_RUNS" not in os.environ:
            SWEEP_FULL_RUNS = 12
    results: dict = {}
    if args.only and not args.no_merge and args.json.is_file():
        results = json.loads(args.json.read_text())
        results["merged"] = True
    results.update({"machine": machine(), "repeats": REPEATS, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                    "sections_measured": list(only), "quick": bool(args.quick)})
    results.setdefault("merged", False)
    paths = None
    if {"openloop", "onefmu"} & set(only):
        paths = dict(zip(("motor", "gear", "cable"), ensure_built(["ServoMotor", "GearTrain", "CablePlant"])))
    elif {"closed", "sweep", "memory", "sweeps", "cable"} & set(only):
        ensure_built()  # the plant FMUs the scenarios need, built outside every timing
    for section in only:
        print(f"{section}...", file=sys.stderr)
        if section == "chain":
            value = chain_section()
        elif section == "closed":
            value = closed_section()
        elif section == "sweep":
            value = sweep_full_section()
        elif section == "openloop":
            value = open_loop_section(paths)
        elif section == "onefmu":
            value = one_fmu_section(paths)
        elif section == "memory":
            value = memory_section()
        elif section == "cable":
            value = cable_section()
        else:
            value = sweep_throughput()
        results[RESULT_KEYS[section]] = value
    args.json.write_text(json.dumps(results, indent=2))
    args.out.write_text(render(results))
    print(args.out.read_text())
    return 0


if __name__ == "__main__":
    if "--worker" in sys.argv:  # one measurement in this (fresh, pinned) process: its JSON on stdout
        task = json.loads(sys.argv[sys.argv.index("--worker") + 1])
        print(json.dumps(WORKER_TASKS[task["section"]](task)))
        sys.exit(0)
    sys.exit(main())
