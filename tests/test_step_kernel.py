"""The compiled step kernel (cosim/step_kernel.py, cosim/native/step_kernel.c) against the master's
Python loop, its reference: bit-identical frames for every algorithm, extrapolation order,
multi-rate setting, decimation and variable type, with events, conditions located by rollback,
algebraic loops, record chunks that fill up, Python blocks, FMI 2.0 and 3.0; the same error, rows
and end for every failure; the Python loop where the kernel cannot be built."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import master, recording, step_kernel
from cosim.fmu_build import TEST_MODELS, ensure_built
from cosim.runner import RunFailed
from cosim.step_kernel import KernelUnavailable

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "scenarios" / "default.toml"
OSCILLATOR = ROOT / "tests" / "models" / "oscillator.toml"


def run_both(scenario, overrides=None, located: bool = False, **kwargs):
    """The same run by the Python loop and by the kernel, the kernel's stretches long and of 7 steps
    (boundaries everywhere): (python, compiled) Results, the second compiled run compared here. The
    kernel must have taken the steps: the Python loop's macro step runs only for a located condition."""
    results, calls = [], {"kernel": 0, "python steps": 0}
    run, macro_step = step_kernel.StepKernel.run, master.Execution._macro_step

    def counted(name, method):
        def call(*args):
            calls[name] += 1
            return method(*args)
        return call

    for kernel, stretch in (("python", None), ("compiled", None), ("compiled", 7)):
        saved = master.KERNEL_STRETCH
        master.KERNEL_STRETCH = stretch or saved
        calls.update({"kernel": 0, "python steps": 0})
        step_kernel.StepKernel.run = counted("kernel", run)
        master.Execution._macro_step = counted("python steps", macro_step)
        try:
            result = cosim.run(scenario, {**(overrides or {}), "simulation.kernel": kernel}, write_files=False,
                               **kwargs)
        except RunFailed as failed:
            result = failed.result
        finally:
            master.KERNEL_STRETCH, step_kernel.StepKernel.run, master.Execution._macro_step = saved, run, macro_step
        results.append(result)
        if kernel == "compiled":
            assert calls["kernel"] > 0 and (located or calls["python steps"] == 0), calls
    python, compiled, short_stretches = results
    assert python.kernel == "python" and compiled.kernel == "compiled"
    assert_identical(python, short_stretches)
    return python, compiled


def assert_identical(python, compiled):
    a, b = python.frame, compiled.frame
    assert list(a.columns) == list(b.columns) and len(a) == len(b) and len(a) > 0
    assert np.array_equal(a.index.to_numpy(), b.index.to_numpy())
    for column in a.columns:
        x, y = a[column].to_numpy(), b[column].to_numpy()
        if x.dtype.kind == "f":
            same = (x == y) | (np.isnan(x) & np.isnan(y))
            assert same.all(), f"{column}: first difference at t = {a.index[np.argmin(same)]}"
        else:
            assert np.array_equal(x, y), column
    assert (python.status, python.error, python.end) == (compiled.status, compiled.error, compiled.end)
    assert python.fired_events == compiled.fired_events


def oscillator(tmp_path, extra: str = "", mass_multiple: int = 1) -> str:
    text = OSCILLATOR.read_text().replace("../../build", str(ROOT / "build"))
    if mass_multiple > 1:
        assert f'fmu = "{ROOT}/build/test_fmus/Mass.fmu"' in text
        text = text.replace(f'fmu = "{ROOT}/build/test_fmus/Mass.fmu"',
                            f'fmu = "{ROOT}/build/test_fmus/Mass.fmu"\nstep_multiple = {mass_multiple}')
    path = tmp_path / "oscillator.toml"
    path.write_text(text + extra)
    return str(path)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("extrapolation", [0, 1, 2])
def test_the_plant_with_its_controller_and_loop_steps_bit_identically(algorithm, extrapolation):
    """The three plant FMUs (the gear-cable algebraic loop, solved in C at every point), the
    controller block, scheduled events (the default scenario's stiffness jump)."""
    python, compiled = run_both(DEFAULT, {"simulation.stop": 0.6, "simulation.algorithm": algorithm,
                                          "simulation.extrapolation": extrapolation})
    assert_identical(python, compiled)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("extrapolation", [0, 1, 2])
@pytest.mark.parametrize("multiple, decimation", [(1, 1), (2, 3), (3, 2)])
def test_multirate_extrapolation_and_decimation_step_bit_identically(test_fmus, tmp_path, algorithm, extrapolation,
                                                                     multiple, decimation):
    events = '\n[[events]]\ntime = 0.0505\nset = "spring.d"\nvalue = 3.0\n'
    python, compiled = run_both(oscillator(tmp_path, events, multiple),
                                {"simulation.stop": 0.3, "simulation.step": 5e-4, "simulation.algorithm": algorithm,
                                 "simulation.extrapolation": extrapolation, "record.decimation": decimation})
    assert_identical(python, compiled)


def test_conditions_and_a_located_event_step_bit_identically(test_fmus, tmp_path):
    events = ('\n[[events]]\nwhen = "mass.x < 0 and time > 0.01"\nlocate = true\nset = "spring.d"\nvalue = 40.0\n'
              '\n[[events]]\nwhen = "mass.v < -0.5"\ndelay = 0.0123\nset = "spring.d"\nvalue = 0.5\n')
    python, compiled = run_both(oscillator(tmp_path, events), {"simulation.stop": 0.6}, located=True)
    assert len(python.fired_events) == 2
    assert_identical(python, compiled)


def test_record_chunks_that_fill_up_many_times(test_fmus, tmp_path, monkeypatch):
    monkeypatch.setattr(recording, "CHUNK_BYTES", 8 * 4 * 16)  # 16 rows a chunk
    python, compiled = run_both(oscillator(tmp_path), {"simulation.stop": 0.0997, "simulation.step": 1e-4})
    assert len(python.frame) == 998
    assert_identical(python, compiled)


@pytest.fixture(scope="module")
def fmi3_fmus():
    paths = ensure_built(["Fmi3Types", "TypesFeedthrough"], source_dir=TEST_MODELS, fmi_version=3)
    return dict(zip(["Fmi3Types", "TypesFeedthrough"], map(str, paths)))


NUMERIC3 = ["float64", "float32", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
            "boolean", "enum"]


def test_every_fmi3_numeric_type_and_array_element_through_the_kernel(fmi3_fmus):
    """Two Fmi3Types chained by every numeric type and an array element; the kernel converts each type
    between float64 and the FMU's own (the String and Binary variables are left unconnected and not
    recorded: those calls would be Python's)."""
    path = fmi3_fmus["Fmi3Types"]
    connections = [f"a.{name}_out -> b.{name}_in" for name in NUMERIC3] + ["a.vector_out[3] -> b.vector_in[1]"]
    recorded = [f"{c}.{name}_{d}" for c in "ab" for name in NUMERIC3 for d in ("in", "out")]
    recorded += [f"{c}.vector_out[{i}]" for c in "ab" for i in (1, 2, 3)] + ["b.matrix_out[2,1]"]
    text = ("connections = [" + ", ".join(f'"{c}"' for c in connections) + "]\n"
            "[simulation]\nstop = 0.05\nstep = 0.01\n"
            f'[record]\nvariables = {recorded!r}\n'.replace("'", '"') +
            f'[components.a]\nfmu = "{path}"\n'
            'parameters = { float64_in = 1.5, float32_in = 0.1, int8_in = -7, uint8_in = 250, int16_in = -30000, '
            'uint16_in = 60000, int32_in = -2000000000, uint32_in = 4000000000, int64_in = -9000000000, '
            'uint64_in = 9000000000, boolean_in = true, enum_in = 2, "vector_in[3]" = 5.0 }\n'
            f'[components.b]\nfmu = "{path}"\n')
    python, compiled = run_both(text)
    assert_identical(python, compiled)
    last = compiled.frame.iloc[-1]
    assert last["b.int64_out"] == -9000000000 and last["b.uint32_out"] == 4000000000 and last["b.boolean_out"]
    assert last["b.float32_out"] == np.float32(0.1) and last["b.vector_out[1]"] == 20.0


def test_strings_stay_with_python_and_the_rest_is_compiled(test_fmus):
    """TypesFeedthrough chained by every FMI 2.0 type, Strings too: the components with String
    transfers (a, b) are stepped by their Python calls inside the kernel's program, c (Integer, Boolean,
    Enumeration and Real, converted by the kernel) by the kernel's own calls."""
    path = ROOT / "build" / "test_fmus" / "TypesFeedthrough.fmu"
    names = ["real", "int", "bool", "string", "enum"]
    connections = [f"a.{n}_out -> b.{n}_in" for n in names] + [f"b.{n}_out -> c.{n}_in" for n in names if n != "string"]
    recorded = ["a.string_out", "b.string_out", "b.real_out"] + [f"c.{n}_out" for n in names if n != "string"]
    text = ("connections = [" + ", ".join(f'"{c}"' for c in connections) + "]\n[simulation]\nstop = 0.1\nstep = 0.01\n"
            "[record]\nvariables = [" + ", ".join(f'"{r}"' for r in recorded) + "]\n"
            f'[components.a]\nfmu = "{path}"\n'
            'parameters = { real_in = 2.5, int_in = 3, bool_in = true, string_in = "x", enum_in = 2, '
            'string_prefix = "p" }\n'
            f'[components.b]\nfmu = "{path}"\nparameters = {{ int_offset = 4 }}\n[components.c]\nfmu = "{path}"\n')
    python, compiled = run_both(text)
    assert_identical(python, compiled)
    last = compiled.frame.iloc[-1]
    assert last["b.string_out"] == "px" and last["c.int_out"] == 3 + 4 and last["c.enum_out"] == 2


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("fault", ["fail_phase = 3", "fail_phase = 4", "fail_phase = 5", "fail_phase = 7",
                                   "nonfinite_time = 0.05", "terminate_time = 0.055"])
def test_failures_and_ends_give_the_same_error_rows_and_end(test_fmus, fmi3_fmus, fmi, fault):
    """A failing set, step (error, fatal), get, a non-finite output and an FMU's end request inside
    the kernel's stretch of steps: the same message, rows, end and status as the Python loop's."""
    if fmi == 3:
        path = fmi3_fmus["TypesFeedthrough"]
    else:
        path = str(ROOT / "build" / "test_fmus" / "TypesFeedthrough.fmu")
    text = ('connections = ["a.real_out -> b.real_in", "b.real_out -> c.real_in"]\n'
            "[simulation]\nstop = 0.1\nstep = 0.01\n"
            f'[record]\nvariables = ["a.real_out", "b.real_out", "c.real_out", "b.counter"]\n'
            f'[components.a]\nfmu = "{path}"\nparameters = {{ real_in = 1.0 }}\n'
            f'[components.b]\nfmu = "{path}"\nparameters = {{ {fault}, fail_time = 0.05 }}\n'
            f'[components.c]\nfmu = "{path}"\n')
    python, compiled = run_both(text)
    assert_identical(python, compiled)
    assert python.status != "ok" or python.end is not None


def test_without_the_library_the_python_loop_steps_and_says_why(test_fmus, tmp_path, monkeypatch):
    monkeypatch.setattr(step_kernel, "_library", [None, "no compiler here"])
    result = cosim.run(oscillator(tmp_path), {"simulation.stop": 0.01}, write_files=False)
    assert result.ok and result.kernel == "python (the step kernel cannot be built here: no compiler here)"
    with pytest.raises(KernelUnavailable, match='kernel = "compiled".*no compiler here'):
        cosim.run(oscillator(tmp_path), {"simulation.stop": 0.01, "simulation.kernel": "compiled"},
                  write_files=False)


def test_auto_is_the_compiled_kernel_and_is_in_the_metadata(test_fmus, tmp_path):
    result = cosim.run(oscillator(tmp_path), {"simulation.stop": 0.01}, output=tmp_path / "out")
    assert result.kernel == "compiled" and cosim.read(tmp_path / "out").kernel == "compiled"


FULL_OPERATION = ROOT / "scenarios" / "full_operation.toml"


def count_python_loop_solutions(monkeypatch) -> list:
    calls = []
    solve = step_kernel.StepKernel._solve_loop
    monkeypatch.setattr(step_kernel.StepKernel, "_solve_loop", lambda self, plan: (calls.append(plan), solve(self, plan)))
    return calls


def test_the_full_operation_with_its_loop_solved_in_c_steps_bit_identically(monkeypatch):
    """Contact, cutting (the contact law's kinks and jumps: Newton, substitution and Brent on the
    gear-cable loop), the strip's condition events: the loop solved in C, never handed to Python."""
    calls = count_python_loop_solutions(monkeypatch)
    python, compiled = run_both(FULL_OPERATION, {"simulation.stop": 1.5})
    assert_identical(python, compiled)
    assert python.fired_events and not calls


def test_without_scipys_compiled_brentq_loops_are_solved_by_python(monkeypatch):
    monkeypatch.setattr(step_kernel, "_brentq_address", [None])
    calls = count_python_loop_solutions(monkeypatch)
    python, compiled = run_both(DEFAULT, {"simulation.stop": 0.3})
    assert_identical(python, compiled)
    assert len(calls) == 2 * 300  # every communication point after the start, in both compiled runs


@pytest.mark.parametrize("fault, by_python", [("", False), ("nonfinite_time = 0.05", True),
                                              ("fail_phase = 4, fail_time = 0.05", False),
                                              ("fail_phase = 5, fail_time = 0.05", False)])
def test_a_loop_that_fails_in_c_gives_the_python_loops_error(test_fmus, monkeypatch, fault, by_python):
    """Two feed-through FMUs in a loop (a.real_out -> b.real_in -> b.real_out -> a.real_in): a
    non-finite output inside a pass hands the loop to Python's LoopSolver, from the same start, which
    says why; a failing get or set (the FMU is in its error state then: nothing can be repeated) is
    reported by the kernel as the Python loop reports it. The same error and rows as the Python
    loop's. Jacobi: the first get of the outputs after a step is the loop's (Gauss-Seidel reads them
    right after the step)."""
    calls = count_python_loop_solutions(monkeypatch)
    path = ROOT / "build" / "test_fmus" / "TypesFeedthrough.fmu"
    text = ('connections = ["a.real_out -> b.real_in", "b.real_out -> a.real_in"]\n'
            '[simulation]\nstop = 0.1\nstep = 0.01\nalgorithm = "jacobi"\n'
            '[record]\nvariables = ["a.real_out", "b.real_out", "a.counter"]\n'
            f'[components.a]\nfmu = "{path}"\nparameters = {{ real_gain = 0.5 }}\n'
            f'[components.b]\nfmu = "{path}"\nparameters = {{ {fault} }}\n')
    python, compiled = run_both(text)
    assert_identical(python, compiled)
    assert (len(calls) > 0) == by_python and python.ok == (not fault)


def test_a_loop_that_c_gives_up_on_is_solved_by_python_and_the_steps_go_on(monkeypatch):
    """With no iteration allowed in C every solution is handed to Python's LoopSolver from the same
    start, and the kernel resumes after the loop: the frames are the Python loop's."""
    monkeypatch.setattr(step_kernel, "LOOP_MAX_ITERATIONS", 0)
    calls = count_python_loop_solutions(monkeypatch)
    python, compiled = run_both(DEFAULT, {"simulation.stop": 0.3})
    assert_identical(python, compiled)
    assert len(calls) == 2 * 300  # every communication point after the start, in both compiled runs
