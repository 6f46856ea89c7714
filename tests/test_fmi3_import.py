"""FMI 3.0 Co-Simulation import: every scalar type and arrays through get, set, connect, record and
results; the terminate request and errors of an FMI 3.0 FMU. The FMUs are the project's own test
models built as FMI 3.0 (tests/models/fmi3_types: every FMI 3.0 scalar type and arrays;
types_feedthrough: the FMI 2.0 test model's faults)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

import cosim
from cosim.checks import ScenarioError
from cosim.fmu_build import TEST_MODELS, ensure_built
from cosim.runner import RunFailed

SCALARS = ["float64", "float32", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
           "boolean", "string", "binary", "enum"]


@pytest.fixture(scope="module")
def fmi3():
    """{identifier: path} of the FMI 3.0 builds of the test models."""
    paths = ensure_built(["Fmi3Types", "TypesFeedthrough"], source_dir=TEST_MODELS, fmi_version=3)
    return {"Fmi3Types": str(paths[0]), "TypesFeedthrough": str(paths[1])}


def _scenario(path: str, body: str = "", name: str = "t", stop: float = 0.1, step: float = 0.01) -> str:
    return f'[simulation]\nstop = {stop}\nstep = {step}\n\n[components.{name}]\nfmu = "{path}"\n{body}\n'


def test_every_fmi3_scalar_type_and_array_element_is_recorded_with_its_dtype(fmi3, tmp_path):
    body = ('parameters = { float64_in = 1.5, float32_in = 0.25, int8_in = -7, uint8_in = 250, int16_in = -30000, '
            'uint16_in = 60000, int32_in = -2000000000, uint32_in = 4000000000, int64_in = -9000000000, '
            'uint64_in = 9000000000, boolean_in = true, string_in = "text", binary_in = "00ff10", '
            'enum_in = 2, "vector_in[2]" = 5.0 }')
    cosim.run(_scenario(fmi3["Fmi3Types"], body), output=tmp_path)
    frame = pd.read_parquet(tmp_path / "result.parquet")
    last = frame.iloc[-1]
    expected = {"float64": 1.5, "float32": 0.25, "int8": -7, "uint8": 250, "int16": -30000, "uint16": 60000,
                "int32": -2000000000, "uint32": 4000000000, "int64": -9000000000, "uint64": 9000000000,
                "boolean": True, "string": "text", "binary": bytes.fromhex("00ff10"), "enum": 2}
    for name, value in expected.items():
        assert last[f"t.{name}_out"] == value, name
    assert frame.dtypes["t.float32_out"] == np.float64 and frame.dtypes["t.int32_out"] == np.int64
    assert frame.dtypes["t.uint32_out"] == np.uint64 and frame.dtypes["t.uint64_out"] == np.uint64
    assert frame.dtypes["t.boolean_out"] == np.bool_ and frame.dtypes["t.int8_out"] == np.int64
    # arrays are their elements: vector_out = 2 vector_in (start [1, 2, 3], element 2 set to 5)
    assert [last[f"t.vector_out[{i}]"] for i in (1, 2, 3)] == [2.0, 10.0, 6.0]
    assert [last[f"t.matrix_out[{i},{j}]"] for i in (1, 2) for j in (1, 2)] == [1.0, 2.0, 3.0, 4.0]


def test_fmi3_values_out_of_an_integer_types_range_are_refused(fmi3):
    for name, value in (("uint8_in", 256), ("int8_in", -129), ("uint64_in", -1)):
        with pytest.raises(ScenarioError, match="does not fit"):
            cosim.load(_scenario(fmi3["Fmi3Types"], f"parameters = {{ {name} = {value} }}"))


def test_fmi3_array_elements_and_every_type_connect_between_fmus(fmi3):
    connections = [f"a.{name}_out -> b.{name}_in" for name in SCALARS] + ["a.vector_out[3] -> b.vector_in[1]"]
    text = "connections = [" + ", ".join(f'"{c}"' for c in connections) + "]\n" + \
        _scenario(fmi3["Fmi3Types"], 'parameters = { string_in = "s", binary_in = "abcd", uint16_in = 7 }', "a") + \
        f'[components.b]\nfmu = "{fmi3["Fmi3Types"]}"\n'
    last = cosim.run(text, write_files=False).frame.iloc[-1]
    assert last["b.string_out"] == "s" and last["b.binary_out"] == bytes.fromhex("abcd") and last["b.uint16_out"] == 7
    assert last["b.vector_out[1]"] == 2 * last["a.vector_out[3]"] == 12.0
    assert last["b.vector_out[2]"] == 4.0  # the elements not connected keep their start values


def test_an_event_changes_a_tunable_fmi3_parameter(fmi3):
    text = _scenario(fmi3["Fmi3Types"]) + '[[events]]\ntime = 0.05\nset = "t.matrix_gain"\nvalue = 2.0\n'
    frame = cosim.run(text, write_files=False).frame
    assert frame["t.matrix_out[2,2]"].loc[0.04] == 4.0 and frame["t.matrix_out[2,2]"].loc[0.05] == 8.0


def test_the_fmi3_build_of_types_feedthrough_runs_like_its_fmi2_build(fmi3):
    from conftest import fmu

    body = 'parameters = { string_in = "abc", string_prefix = "p-", int_in = 3, enum_in = "green", real_in = 2.0 }'
    two = cosim.run(_scenario(fmu("TypesFeedthrough"), body, stop=1.0), write_files=False).frame
    three = cosim.run(_scenario(fmi3["TypesFeedthrough"], body, stop=1.0), write_files=False).frame
    pd.testing.assert_frame_equal(two, three)
    assert three["t.string_out"].iloc[-1] == "p-abc"


def test_an_fmi3_terminate_request_is_a_clean_end(fmi3):
    result = cosim.run(_scenario(fmi3["TypesFeedthrough"], "parameters = { terminate_time = 0.055 }"),
                       write_files=False)
    assert result.ok and result.end is not None and result.frame.index[-1] == pytest.approx(0.055)
    assert "terminateSimulation" in result.end["message"]
    assert result.frame["t.x_out"].iloc[-1] == pytest.approx(math.exp(-0.055), rel=1e-8)


@pytest.mark.parametrize("phase", [3, 7])  # an error, a fatal error in fmi3DoStep
def test_an_fmi3_step_error_fails_the_run_and_keeps_the_rows(fmi3, phase):
    with pytest.raises(RunFailed) as info:
        cosim.run(_scenario(fmi3["TypesFeedthrough"], f"parameters = {{ fail_phase = {phase}, fail_time = 0.05 }}"),
                  write_files=False)
    assert "fmi3DoStep" in str(info.value) and ("fmi3Fatal" if phase == 7 else "fmi3Error") in str(info.value)
    result = info.value.result
    assert result.frame.index[-1] == pytest.approx(0.05)
    assert not [w for w in result.warnings if "Terminate" in w or "FreeInstance" in w], result.warnings


def test_cosim_run_and_validate_take_an_fmi3_fmu(fmi3, tmp_path):
    from cosim.validate import validate

    assert validate(fmi3["Fmi3Types"]) == []
    result = cosim.run(fmi3["Fmi3Types"], {"Fmi3Types.string_in": "alone"}, output=tmp_path)
    assert result.ok and result.frame["Fmi3Types.string_out"].iloc[-1] == "alone"


def test_an_integer_connection_may_widen_but_not_narrow(fmi3):
    two = f'[components.b]\nfmu = "{fmi3["Fmi3Types"]}"\n'
    with pytest.raises(ScenarioError, match="may not fit"):
        cosim.load('connections = ["a.int32_out -> b.int8_in"]\n' + _scenario(fmi3["Fmi3Types"], name="a") + two)
    with pytest.raises(ScenarioError, match="may not fit"):
        cosim.load('connections = ["a.int8_out -> b.uint8_in"]\n' + _scenario(fmi3["Fmi3Types"], name="a") + two)
    text = 'connections = ["a.int8_out -> b.int64_in"]\n' + _scenario(fmi3["Fmi3Types"], "parameters = { int8_in = -5 }",
                                                                     name="a") + two
    assert cosim.run(text, write_files=False).frame["b.int64_out"].iloc[-1] == -5


def test_an_array_element_is_recorded_by_its_exact_name(fmi3):
    frame = cosim.run(_scenario(fmi3["Fmi3Types"], '[record]\nvariables = ["t.vector_out[2]", "t.matrix_out[1,*"]'),
                      write_files=False).frame
    assert list(frame.columns) == ["t.vector_out[2]", "t.matrix_out[1,1]", "t.matrix_out[1,2]"]
