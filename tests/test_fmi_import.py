"""Any standard FMU in: FMI 2.0 Co-Simulation of every variable type through get, set, connect,
record, events and results; the FMI state machine after errors; an FMU's request to end the run;
the DefaultExperiment; `cosim validate` accepting exactly what `cosim run` accepts.

The FMU under test is tests/models/types_feedthrough (TypesFeedthrough): every type in and out, a
state with an exact start value, a terminate request and an error injectable in each FMI phase."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import cosim
from cosim.checks import ScenarioError
from cosim.runner import RunFailed
from cosim.validate import validate

from conftest import fmu

FAIL_PHASES = {1: "fmi2EnterInitializationMode", 2: "fmi2ExitInitializationMode", 3: "fmi2DoStep", 4: "fmi2Get",
               5: "fmi2Set", 7: "fmi2DoStep", 8: "fmi2SetupExperiment"}


def _scenario(body: str = "", stop: float = 0.1, step: float = 0.01, name: str = "ft") -> str:
    return f"""
[simulation]
stop = {stop}
step = {step}

[components.{name}]
fmu = "{fmu('TypesFeedthrough')}"
{body}
"""


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


# ---- every type: get, set, record, results -------------------------------------------------------


def test_every_type_is_recorded_by_default_with_its_dtype_in_the_parquet_file(tmp_path):
    text = _scenario('parameters = { string_in = "abc", string_prefix = "pre-", int_in = 4, int_offset = 3, '
                     'bool_in = true, enum_in = "blue", real_in = 2.5, real_gain = 2.0 }')
    result = cosim.run(text, output=tmp_path)
    frame = pd.read_parquet(tmp_path / "result.parquet")
    last = frame.iloc[-1]
    assert last["ft.string_out"] == "pre-abc" and last["ft.int_out"] == 7 and last["ft.real_out"] == 5.0
    assert bool(last["ft.bool_out"]) is True and last["ft.enum_out"] == 3  # "blue" is the third item
    dtypes = frame.dtypes
    assert dtypes["ft.real_out"] == np.float64 and dtypes["ft.int_out"] == np.int64
    assert dtypes["ft.bool_out"] == np.bool_ and dtypes["ft.enum_out"] == np.int64
    assert frame["ft.string_out"].map(type).eq(str).all()
    assert list(result.frame.columns) == list(frame.columns)


def test_typed_connections_carry_every_type_between_two_fmus(tmp_path):
    text = _scenario('parameters = { string_in = "x", string_prefix = "a-", int_in = 2, bool_in = true, enum_in = 3, '
                     "real_in = 1.5 }", name="first") + f"""
[components.second]
fmu = "{fmu('TypesFeedthrough')}"
parameters = {{ string_prefix = "b-", int_offset = 10, bool_invert = true, real_gain = 3.0 }}
"""
    text = "connections = [\"first.real_out -> second.real_in\", \"first.int_out -> second.int_in\", " \
           "\"first.bool_out -> second.bool_in\", \"first.string_out -> second.string_in\", " \
           "\"first.enum_out -> second.enum_in\"]\n" + text
    for algorithm in ("jacobi", "gauss-seidel"):
        result = cosim.run(text, {"simulation.algorithm": algorithm}, output=tmp_path / algorithm)
        last = result.frame.iloc[-1]
        assert last["second.string_out"] == "b-a-x"
        assert last["second.int_out"] == 12 and last["second.real_out"] == 4.5
        assert bool(last["second.bool_out"]) is False and last["second.enum_out"] == 3
        notes = json.loads((tmp_path / algorithm / "metadata.json").read_text())["notes"]
        assert any("first.real_out -> second.real_in" in n and "no unit" in n for n in notes)  # the unit rule


@pytest.mark.parametrize("left, right, message", [
    ("first.real_out", "second.int_in", "Real"),
    ("first.int_out", "second.real_in", "Integer"),
    ("first.bool_out", "second.int_in", "Boolean"),
    ("first.string_out", "second.real_in", "String"),
    ("first.int_out", "second.enum_in", "Enumeration"),
])
def test_connections_across_kinds_are_refused_naming_both_ends(left, right, message):
    text = f'connections = ["{left} -> {right}"]\n' + _scenario(name="first") + \
        f'[components.second]\nfmu = "{fmu("TypesFeedthrough")}"\n'
    with pytest.raises(ScenarioError) as info:
        cosim.load(text)
    assert "type mismatch" in str(info.value) and left in str(info.value) and message in str(info.value)


def test_integer_to_integer_connection_is_accepted():
    text = 'connections = ["first.counter -> second.int_in"]\n' + _scenario(name="first") + \
        f'[components.second]\nfmu = "{fmu("TypesFeedthrough")}"\n'
    result = cosim.run(text, write_files=False)
    assert list(result.frame["second.int_out"].iloc[-3:]) == list(result.frame["first.counter"].iloc[-3:])


def test_start_values_of_every_type_are_checked():
    for value, expected in (('"abc"', "expected an integer"), ("1.5", "expected an integer")):
        with pytest.raises(ScenarioError, match=expected):
            cosim.load(_scenario(f"parameters = {{ int_in = {value} }}"))
    with pytest.raises(ScenarioError, match="String: expected a quoted string"):
        cosim.load(_scenario("parameters = { string_in = 3 }"))
    with pytest.raises(ScenarioError, match="Boolean: expected true or false"):
        cosim.load(_scenario("parameters = { bool_in = 1 }"))
    with pytest.raises(ScenarioError, match="expected one of"):
        cosim.load(_scenario('parameters = { enum_in = "purple" }'))
    with pytest.raises(ScenarioError, match="is not a value of the enumeration"):
        cosim.load(_scenario("parameters = { enum_in = 7 }"))


def test_events_set_strings_booleans_and_integers():
    text = _scenario('parameters = { string_in = "x" }') + """
[[events]]
time = 0.05
set = "ft.string_in"
value = "after"

[[events]]
time = 0.05
set = "ft.bool_in"
value = true

[[events]]
when = "ft.counter >= 3"
set = "ft.int_in"
value = 9
"""
    frame = cosim.run(text, write_files=False).frame
    assert frame["ft.string_out"].loc[0.04] == "x" and frame["ft.string_out"].loc[0.05] == "after"
    assert not frame["ft.bool_out"].loc[0.04] and frame["ft.bool_out"].loc[0.05]
    assert frame["ft.int_out"].loc[0.02] == 0 and frame["ft.int_out"].loc[0.03] == 9


def test_a_condition_on_a_string_is_refused():
    text = _scenario() + '[[events]]\nwhen = "ft.string_out > 1"\nset = "ft.int_in"\nvalue = 1\n'
    with pytest.raises(ScenarioError, match="not a number"):
        cosim.load(text)


def test_the_exact_start_value_of_a_state_is_set_by_an_override():
    frame = cosim.run(_scenario("[record]\nvariables = [\"ft.x_out\"]", stop=1.0), {"ft.x": 2.0},
                      write_files=False).frame
    time = frame.index.to_numpy()
    assert np.allclose(frame["ft.x_out"], 2.0 * np.exp(-time), rtol=1e-8, atol=0)
    with pytest.raises(ScenarioError, match="output"):  # a calculated output is no start value
        cosim.load(_scenario(), {"ft.x_out": 2.0})


def test_the_default_experiment_fills_what_the_scenario_leaves_out(tmp_path):
    from cosim.descriptions import read_fmu

    experiment = read_fmu(fmu("TypesFeedthrough")).default_experiment
    text = f'[components.ft]\nfmu = "{fmu("TypesFeedthrough")}"\n'
    structure = cosim.load(text)
    assert structure.settings.stop == experiment.stop and structure.settings.step == experiment.step
    assert any("DefaultExperiment of ft" in note for note in structure.notes)
    assert cosim.load(text, {"simulation.stop": 0.5}).settings.stop == 0.5  # the scenario's word wins


def test_cosim_run_takes_one_fmu_with_set(tmp_path):
    proc = _cli("run", fmu("TypesFeedthrough"), "-o", str(tmp_path), "--set", "TypesFeedthrough.string_in='hi'",
                "--set", "simulation.stop=0.2")
    assert proc.returncode == 0, proc.stderr
    frame = pd.read_parquet(tmp_path / "result.parquet")
    assert frame.index[-1] == pytest.approx(0.2) and frame["TypesFeedthrough.string_out"].iloc[-1] == "hi"


# ---- the end of a run: a terminate request, errors, the state machine ------------------------------


def test_a_terminate_request_is_a_clean_end_at_the_last_successful_time(tmp_path):
    proc = _cli("run", "-o", str(tmp_path), _write(tmp_path, _scenario("parameters = { terminate_time = 0.055 }")))
    assert proc.returncode == 0, proc.stderr
    assert "ended" in proc.stdout and "0.055" in proc.stdout and "Traceback" not in proc.stderr
    frame = pd.read_parquet(tmp_path / "result.parquet")
    assert frame.index[-1] == pytest.approx(0.055) and frame.index[-2] == pytest.approx(0.05)
    assert frame["ft.x_out"].iloc[-1] == pytest.approx(math.exp(-0.055), rel=1e-8)  # the state reached then
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["status"] == "ok" and meta["end"]["time_s"] == pytest.approx(0.055)


def test_a_terminate_request_on_a_grid_point_keeps_one_row_there():
    result = cosim.run(_scenario("parameters = { terminate_time = 0.05 }"), write_files=False)
    assert result.ok and result.frame.index[-1] == pytest.approx(0.05)
    assert result.frame.index.is_unique


@pytest.mark.parametrize("phase", sorted(FAIL_PHASES))
def test_an_error_in_each_fmi_phase_fails_the_run_cleanly_and_keeps_the_rows(tmp_path, phase):
    text = _scenario(f"parameters = {{ fail_phase = {phase}, fail_time = 0.05 }}")
    if phase == 5:  # an input set fails: the input must be connected
        text = 'connections = ["source.real_out -> ft.real_in"]\n' + text + \
            f'[components.source]\nfmu = "{fmu("TypesFeedthrough")}"\n'
    proc = _cli("run", "-o", str(tmp_path), _write(tmp_path, text))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert FAIL_PHASES[phase] in proc.stderr and "component 'ft'" in proc.stderr
    meta = json.loads((tmp_path / "metadata.json").read_text())
    assert meta["status"] == "failed"
    frame = pd.read_parquet(tmp_path / "result.parquet")
    if phase in (3, 4, 5, 7):  # failed in the step loop: the rows before it are kept
        assert frame.index[-1] >= 0.04 - 1e-12
    # the teardown followed the state machine: an instance in the error state was not terminated
    # (the framework logs and refuses an illegal call, which would show as a teardown problem)
    assert not [w for w in meta["warnings"] if "Terminate" in w or "FreeInstance" in w], meta["warnings"]


def test_an_error_in_terminate_is_reported_and_costs_no_result(tmp_path):
    result = cosim.run(_scenario("parameters = { fail_phase = 6 }"), output=tmp_path)
    assert result.ok and len(result.frame) == 11
    assert any("fmi2Terminate returned fmi2Error" in w for w in result.warnings)


def test_a_failed_instantiation_is_reported_with_the_fmus_log(tmp_path):
    with pytest.raises(RunFailed) as info:
        cosim.run(_scenario(name="fail_instantiate_me"), output=tmp_path)
    assert "Instantiate failed" in str(info.value) and (tmp_path / "metadata.json").is_file()


def test_a_slave_cache_never_reuses_a_failed_instance():
    from cosim.slaves import SlaveCache

    cache = SlaveCache()
    try:
        cosim.run(_scenario(), write_files=False, cache=cache)
        healthy = next(iter(cache._slaves.values()))
        cosim.run(_scenario(), write_files=False, cache=cache)
        assert next(iter(cache._slaves.values())) is healthy  # a run that ended well: reset and reused
        with pytest.raises(RunFailed):
            cosim.run(_scenario("parameters = { fail_phase = 3, fail_time = 0.02 }"), write_files=False, cache=cache)
        assert healthy.state == "freed"
        result = cosim.run(_scenario('parameters = { string_in = "again" }'), write_files=False, cache=cache)
        assert result.ok and result.frame["ft.string_out"].iloc[-1] == "again" and len(cache) == 1
        assert next(iter(cache._slaves.values())) is not healthy
    finally:
        cache.close()


def test_results_are_written_whole_and_a_format_switch_leaves_no_stale_file(tmp_path):
    from cosim.results import read_frame

    text = _scenario('parameters = { string_in = "one" }')
    cosim.run(text, output=tmp_path)
    cosim.run(text, {"ft.string_in": "two"}, output=tmp_path, fmt="csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metadata.json", "result.csv"]  # no temporary, no parquet
    assert read_frame(tmp_path)["ft.string_out"].iloc[-1] == "two"


def test_an_output_folder_that_cannot_be_written_is_found_before_simulating(tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("a file, not a folder")
    proc = _cli("run", _write(tmp_path, _scenario()), "-o", str(blocker / "run"))
    assert proc.returncode == 2 and "output.folder" in proc.stderr and "Traceback" not in proc.stderr
    assert "status" not in proc.stdout  # nothing simulated


def test_a_non_finite_connected_output_stops_the_run_naming_it():
    text = 'connections = ["first.real_out -> second.real_in"]\n' + \
        _scenario("parameters = { nonfinite_time = 0.03 }", name="first") + \
        f'[components.second]\nfmu = "{fmu("TypesFeedthrough")}"\n'
    with pytest.raises(RunFailed) as info:
        cosim.run(text, write_files=False)
    message = str(info.value)  # the source is blamed, not the FMU that refused its NaN input
    assert "component 'first'" in message and "non-finite values in first.real_out" in message
    assert "second then failed" in message
    frame = info.value.result.frame
    assert np.isfinite(frame["first.real_out"]).all() and frame.index[-1] == pytest.approx(0.02)


# ---- cosim validate accepts exactly what cosim run accepts ------------------------------------------


def _rewritten(tmp_path: Path, name: str, edit, source: str | None = None) -> Path:
    """A copy of an FMU (TypesFeedthrough.fmu) whose modelDescription.xml went through `edit`."""
    source, target = Path(source or fmu("TypesFeedthrough")), tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return target


def _model_exchange_only(xml: str) -> str:
    start, end = xml.index("<CoSimulation"), xml.index("</CoSimulation>") + len("</CoSimulation>")
    return xml[:start] + '<ModelExchange modelIdentifier="TypesFeedthrough"/>' + xml[end:]


def test_validate_and_run_agree_on_fmus_cosim_cannot_run(tmp_path):
    bad = [_rewritten(tmp_path, "me_only", _model_exchange_only),
           _rewritten(tmp_path, "fmi1", lambda xml: xml.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'))]
    good = Path(fmu("TypesFeedthrough"))
    proc = _cli("validate", str(bad[0]), str(good), str(bad[1]))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stdout
    assert "Co-Simulation" in lines and "FMI 1.0" in lines  # both bad ones reported ...
    assert f"{good}: no problems" in lines  # ... and the good one between them
    for path in bad:
        with pytest.raises(ScenarioError):
            cosim.load(f'[simulation]\nstop = 1\nstep = 0.1\n[components.m]\nfmu = "{path}"\n')
    assert validate(good) == []


def test_validate_reports_a_non_finite_output(tmp_path):
    """The same model built with NaN from the start (nonfinite_time = 0): validate names the output."""
    import re
    import shutil

    from cosim.fmu_build import TEST_MODELS, build_fmu

    folder = tmp_path / "nan_model" / "types_feedthrough"
    shutil.copytree(TEST_MODELS / "types_feedthrough", folder)
    table = folder / "variables.toml"
    text, count = re.subn(r'(name = "nonfinite_time"\n(?:[^\[\n][^\n]*\n)*?start = )[^\n]+', r"\g<1>0.0",
                          table.read_text())
    assert count == 1, "the variable table changed shape"
    table.write_text(text)
    problems = validate(build_fmu(folder, tmp_path / "out"))
    # the run itself fails where the value appears (a recorded output nobody reads is checked too)
    assert any("real_out" in p and "non-finite output" in p for p in problems), problems


def _write(tmp_path: Path, text: str) -> str:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return str(path)


def test_after_fatal_no_fmi_function_is_called_again():
    """FMI 2.0, 2.1.3: after fmi2Fatal 'it is not possible to call any other function' — not even
    fmi2FreeInstance; the instance is left to the process, its folder removed."""
    from cosim.descriptions import read_fmu
    from cosim.slaves import ComponentError, make_slave

    slave = make_slave("ft", read_fmu(fmu("TypesFeedthrough")))
    slave.bind([], [], np.zeros(0), [], np.zeros(0))
    slave.initialize(0.0, 1.0, {"fail_phase": 7, "fail_time": 0.0})
    with pytest.raises(ComponentError, match="fmi2Fatal"):
        slave.do_step(0.0, 0.01)
    calls = []
    for name in ("fmi2Terminate", "fmi2FreeInstance", "fmi2Reset"):
        slave._fmu._functions[name] = lambda *args, name=name: calls.append(name) or 0
    slave._fmu.freeInstance = lambda: calls.append("freeInstance")
    with pytest.raises(ComponentError, match="fatal"):
        slave.reset()
    slave.free()
    assert calls == [] and slave.state == "freed" and not Path(slave._unzipdir).exists()


@pytest.mark.parametrize("flag, two, message", [
    ("canBeInstantiatedOnlyOncePerProcess", True, "only once per process"),
    ("needsExecutionTool", False, "needs its execution tool"),
])
def test_capability_flags_that_forbid_a_scenario_are_honoured(tmp_path, flag, two, message):
    path = _rewritten(tmp_path, flag, lambda xml: xml.replace("<CoSimulation", f'<CoSimulation {flag}="true"', 1))
    text = f'[simulation]\nstop = 0.1\nstep = 0.01\n[components.a]\nfmu = "{path}"\n'
    if two:
        with pytest.raises(ScenarioError, match=message):
            cosim.load(text + f'[components.b]\nfmu = "{path}"\n')
        assert cosim.load(text).components["a"]  # one instance is fine
    else:
        with pytest.raises(ScenarioError, match=message):
            cosim.load(text)


def test_an_unknown_feedthrough_setting_is_refused():
    with pytest.raises(ScenarioError, match="simulation.feedthrough"):
        cosim.load(_scenario(), {"simulation.feedthrough": "late"})


# ---- a condition located inside the macro step: rollback by the FMU state, bisection ----------------


def _oscillator(locate: bool, step: float = 1e-3) -> str:
    return f"""
connections = ["spring.f -> mass.f", "mass.x -> spring.x", "mass.v -> spring.v"]
[simulation]
stop = 0.3
step = {step}
[components.mass]
fmu = "{fmu('Mass')}"
parameters = {{ x0 = 0.1 }}
[components.spring]
fmu = "{fmu('SpringDamper')}"
[[events]]
when = "mass.x < 0"
locate = {str(locate).lower()}
set = "spring.d"
value = 20.0
"""


def test_a_located_condition_is_found_inside_the_step_and_its_event_applied_there():
    boundary = cosim.run(_oscillator(False), write_files=False)
    located = cosim.run(_oscillator(True), write_files=False)
    held_boundary, held = boundary.fired_events[0]["held_s"], located.fired_events[0]["held_s"]
    x = boundary.frame["mass.x"]
    after = x.index[x.lt(0)][0]  # the first grid point where it holds: the boundary's event time
    before = x.index[x.index.get_loc(after) - 1]
    assert held_boundary == pytest.approx(after)
    crossing = before + (after - before) * x[before] / (x[before] - x[after])  # x is straight there (x'' ~ 0)
    assert before < held < after and abs(held - crossing) < 2e-6, (held, crossing)
    assert located.fired_events[0]["applied_s"] == held  # applied where it was found
    # (the located instant is the co-simulated trajectory's crossing: against the oscillator's analytic
    # first zero, 0.16228 s, both runs carry the coupling's phase error at H = 1 ms, about 3e-4 s)
    # the damping came in earlier: the located run is already slower at the next grid point
    assert abs(located.frame["mass.v"].loc[after]) < abs(boundary.frame["mass.v"].loc[after])
    assert list(located.frame.index) == list(boundary.frame.index)  # the record stays on the grid


def test_locate_is_refused_where_a_component_cannot_be_rolled_back(tmp_path):
    with_block = _oscillator(True).replace('"spring.f -> mass.f", ', "").replace(
        "[[events]]", '[reference]\ntarget = "mass.f"\nkind = "constant"\nvalue = 0.0\n\n[[events]]')
    with pytest.raises(ScenarioError, match="reference is a Python block"):
        cosim.load(with_block)
    with pytest.raises(ScenarioError, match="no delay"):
        cosim.load(_oscillator(True).replace("locate = true", "locate = true\ndelay = 0.01"))
    no_state = _rewritten(tmp_path, "no_state", lambda xml: xml.replace('canGetAndSetFMUstate="true"',
                                                                        'canGetAndSetFMUstate="false"'),
                          source=fmu("SpringDamper"))
    with pytest.raises(ScenarioError, match="canGetAndSetFMUstate"):
        cosim.load(_oscillator(True).replace(fmu("SpringDamper"), str(no_state)))
    assert cosim.load(_oscillator(False).replace(fmu("SpringDamper"), str(no_state)))  # at the boundary it runs


def test_value_references_are_unique_per_type_only_in_fmi2(tmp_path):
    """FMI 2.0 numbers each type's value references on its own (OpenModelica from 0 for each): a Real
    sharing an Integer's value reference must not lend it its start value."""
    import re

    from cosim.descriptions import read_fmu
    from cosim.slaves import make_slave

    def share(xml: str) -> str:
        vr = re.search(r'name="int_in" valueReference="(\d+)"', xml).group(1)
        return re.sub(r'(name="real_gain" valueReference=")\d+', rf"\g<1>{vr}", xml)

    model = read_fmu(_rewritten(tmp_path, "shared_vr", share))
    assert model.variables["real_gain"].value_reference == model.variables["int_in"].value_reference
    slave = make_slave("ft", model)
    try:
        slave.bind(["int_in"], [], np.zeros(0), [], np.zeros(0))  # the Real's 1.0 is no start of the Integer
        assert list(slave.input_values) == [0.0]
    finally:
        slave.free()


def test_an_end_on_a_recorded_row_keeps_that_row_as_recorded():
    """Jacobi: the second FMU has stepped past the end when the first ends on a grid point; the row
    there is the one recorded before the step, not the values after it."""
    text = 'connections = ["first.real_out -> second.real_in"]\n' + \
        _scenario(name="second") + \
        f'[components.first]\nfmu = "{fmu("TypesFeedthrough")}"\nparameters = {{ terminate_time = 0.05 }}\n'
    frame = cosim.run(text, {"simulation.algorithm": "jacobi"}, write_files=False).frame  # second steps first
    assert frame.index[-1] == pytest.approx(0.05) and frame.index.is_unique
    assert frame["second.counter"].iloc[-1] == 5 and frame["second.x_out"].iloc[-1] == pytest.approx(math.exp(-0.05))


def test_teardown_problems_are_reported_once_by_a_cached_instance():
    from cosim.slaves import SlaveCache

    cache = SlaveCache()
    try:
        first = cosim.run(_scenario("parameters = { fail_phase = 6 }"), write_files=False, cache=cache)
        second = cosim.run(_scenario(), write_files=False, cache=cache)
        assert any("fmi2Terminate" in w for w in first.warnings)
        assert not any("fmi2Terminate" in w for w in second.warnings)
    finally:
        cache.close()
