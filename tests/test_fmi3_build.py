"""FMI 3.0 export: the framework's FMI 3.0 layer (models_src/framework/fmi3_api.c) built from the same
sources as the FMI 2.0 FMUs (`cosim build --fmi 3`): every FMI 3.0 FMU validates, carries its FMI 3.0
sources and says what it does; a model builds as the FMI versions its table allows, each with a
content hash of its own; the plant built as FMI 3.0 co-simulates bit for bit as its FMI 2.0 build;
fmpy's simulate_fmu and cosim agree on each FMU alone; the table syntax of the FMI 3.0-only types and
arrays. The FMUs driven call by call: tests/test_fmi3_fmu.py; cosim's import side of FMI 3.0:
tests/test_fmi3_import.py."""


from __future__ import annotations

import json
import re
import shutil
import sys
import zipfile

import numpy as np
import pandas as pd
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import cosim
from conftest import write_table
from cosim import cli
from cosim.fmu_build import (
    MODELS_SRC, TEST_MODELS, BuildError, build_fmu, default_out_dir, ensure_built, generate_header,
    generate_table_source, load_table, model_identifiers, source_files, source_hash,
)

PLANT = ["CablePlant", "GearTrain", "ServoMotor"]
TYPES = TEST_MODELS / "fmi3_types"
SCALARS = ["float64", "float32", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
           "boolean", "string", "binary", "enum"]
FMI3_TYPE = {"float64": "Float64", "float32": "Float32", "int8": "Int8", "uint8": "UInt8", "int16": "Int16",
             "uint16": "UInt16", "int32": "Int32", "uint32": "UInt32", "int64": "Int64", "uint64": "UInt64",
             "boolean": "Boolean", "string": "String", "binary": "Binary", "enum": "Enumeration"}


# ---- the FMUs and their model descriptions ----------------------------------------------------------


def test_every_fmi3_fmu_validates_and_carries_its_fmi3_sources(fmi3_fmus):
    for identifier, path in fmi3_fmus.items():
        assert validate_fmu(path) == [], identifier
        md = read_model_description(path)
        assert (md.fmiVersion, md.coSimulation.modelIdentifier) == ("3.0", identifier)
        names = zipfile.ZipFile(path).namelist()
        assert f"binaries/x86_64-linux/{identifier}.so" in names
        assert "sources/fmi3_api.c" in names and "sources/fmi2_api.c" not in names
        assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == source_files(3)
        (time,) = [v for v in md.modelVariables if v.causality == "independent"]
        others = {v.valueReference for v in md.modelVariables if v is not time}
        assert (time.name, time.type, time.unit) == ("time", "Float64", "s")
        assert time.valueReference == len(others) and time.valueReference not in others  # the first free one
        cs = md.coSimulation
        assert (cs.canGetAndSetFMUstate, cs.canSerializeFMUstate, cs.hasEventMode,
                cs.canHandleVariableCommunicationStepSize) == (True, True, False, True)
        if identifier != "Fmi3Types":  # the same model as its FMI 2.0 build: the same variables, in order
            md2 = read_model_description(str(ensure_built([identifier], source_dir=TEST_MODELS if identifier ==
                                                          "TypesFeedthrough" else MODELS_SRC)[0]))
            assert [v.name for v in md.modelVariables if v is not time] == [v.name for v in md2.modelVariables]
            assert md.instantiationToken != md2.guid


def test_the_fmi3_types_description_declares_every_type_and_the_arrays(fmi3_fmus):
    md = read_model_description(fmi3_fmus["Fmi3Types"])
    var = {v.name: v for v in md.modelVariables}
    for name in SCALARS:
        assert var[f"{name}_in"].type == var[f"{name}_out"].type == FMI3_TYPE[name], name
    (color,) = md.typeDefinitions
    assert color.name == "Color" and [(i.name, i.value) for i in color.items] == [
        ("red", "1"), ("green", "2"), ("blue", "3")]
    assert var["enum_in"].declaredType is color
    assert (var["string_in"].start, var["binary_in"].start, var["int64_in"].start) == ("s", "c0ffee", "-64")
    assert (var["vector_in"].shape, var["vector_in"].start) == ((3,), "1.0 2.0 3.0")
    assert var["vector_out"].shape == (3,) and var["matrix_out"].shape == (2, 2)
    assert var["float64_in"].unit is None and var["matrix_gain"].unit == "1"
    assert var["matrix_gain"].variability == "tunable"
    dependencies = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    assert dependencies == {**{f"{n}_out": [f"{n}_in"] for n in SCALARS}, "vector_out": ["vector_in"],
                            "matrix_out": []}
    assert {u.variable.name for u in md.initialUnknowns} == set(dependencies)
    # TypesFeedthrough maps its FMI 2.0 types: Real Float64, Integer Int32, an Enumeration of Int64
    md = read_model_description(fmi3_fmus["TypesFeedthrough"])
    var = {v.name: v for v in md.modelVariables}
    assert [var[n].type for n in ("real_in", "int_in", "bool_in", "string_in", "enum_in")] == [
        "Float64", "Int32", "Boolean", "String", "Enumeration"]
    assert (var["x"].initial, var["x"].start, var["string_prefix"].start) == ("exact", "1.0", "")


def test_cosim_build_and_validate_take_fmi3(fmi3_fmus, capsys):
    """`cosim build --fmi 3` (up to date: nothing rebuilt) and `cosim validate` of the FMI 3.0 FMUs, in
    this process (tests/test_build.py runs `cosim validate` as a user does)."""
    assert cli.main(["build", "--fmi", "3"]) == 0
    build = capsys.readouterr()
    assert "building" not in build.out, build.out + build.err
    assert [line.split()[0] for line in build.out.splitlines()] == [
        str(default_out_dir(MODELS_SRC, 3) / f"{i}.fmu") for i in PLANT]
    code = cli.main(["validate", *fmi3_fmus.values()])
    validate = capsys.readouterr()
    assert code == 0, validate.out + validate.err
    assert validate.out.count(": no problems") == len(fmi3_fmus)


# ---- one version or both -------------------------------------------------------------------------------


def test_an_fmi3_only_model_has_no_fmi2_build(tmp_path):
    with pytest.raises(BuildError, match=r"Fmi3Types builds as FMI 3\.0 only \(\[model\] fmi = \[3\] in "
                                         r"tests/models/fmi3_types/variables\.toml\): no FMI 2\.0 build"):
        build_fmu(TYPES, tmp_path, fmi_version=2)
    with pytest.raises(BuildError, match="no FMI 2.0 build"):
        ensure_built(["Fmi3Types"], source_dir=TEST_MODELS, out_dir=tmp_path)
    assert "Fmi3Types" not in model_identifiers(TEST_MODELS, fmi_version=2)
    assert default_out_dir(TEST_MODELS, 3) == default_out_dir(TEST_MODELS) / "fmi3"
    with pytest.raises(BuildError, match="cosim builds FMI 2.0"):
        ensure_built(fmi_version=4)


def test_fmi3_builds_have_hash_records_of_their_own(tmp_path, reused_builds):
    """A model marked fmi = [2] is left out of an FMI 3.0 build of its set, one marked [2, 3] builds as
    both, each version with its own content hash and record (the build itself: conftest's
    reused_builds)."""
    own = tmp_path / "set"
    shutil.copytree(TEST_MODELS / "mass", own / "mass")
    shutil.copytree(TEST_MODELS / "spring_damper", own / "spring")
    table = own / "spring" / "variables.toml"
    table.write_text(table.read_text().replace('[model]\n', '[model]\nfmi = [2]\n', 1))
    assert source_hash(own / "mass", 2) != source_hash(own / "mass", 3)
    messages = []
    (path,) = ensure_built(source_dir=own, out_dir=tmp_path / "out", fmi_version=3, log=messages.append)
    assert path == tmp_path / "out" / "Mass.fmu" and read_model_description(str(path)).fmiVersion == "3.0"
    assert messages == [f"building Mass.fmu (FMI 3.0) from {own / 'mass'}/"]
    assert reused_builds == [(own / "mass", tmp_path / "out", 3)]
    ensure_built(source_dir=own, out_dir=tmp_path / "out", fmi_version=3, log=messages.append)
    assert len(messages) == 1  # up to date
    recorded = json.loads((tmp_path / "out" / ".build_hash.json").read_text())
    assert recorded == {"Mass (FMI 3.0)": source_hash(own / "mass", 3)}
    with pytest.raises(BuildError, match=r"SpringDamper builds as FMI 2\.0 only"):
        ensure_built(["SpringDamper"], source_dir=own, out_dir=tmp_path / "out", fmi_version=3)


# ---- the plant as FMI 3.0 is the plant as FMI 2.0 ------------------------------------------------------------

COMPONENTS = {"motor": "ServoMotor", "gear": "GearTrain", "cable": "CablePlant"}


@pytest.mark.parametrize("scenario", ["default.toml", "constant_force_stiffness_jump.toml"])
def test_the_plant_built_as_fmi3_co_simulates_bit_for_bit_as_its_fmi2_build(fmi3_fmus, scenario):
    """The same C code behind either FMI layer, the same communication points: the frames are equal
    bit for bit (no tolerance), every recorded signal of every component and Python block."""
    path = MODELS_SRC.parent / "scenarios" / scenario
    two = cosim.run(path, write_files=False)
    three = cosim.run(path, {f"components.{name}.fmu": fmi3_fmus[identifier]
                             for name, identifier in COMPONENTS.items()}, write_files=False)
    assert two.status == three.status == "ok"
    assert len(two.frame) > 1000 and list(two.frame.columns) == list(three.frame.columns)
    pd.testing.assert_frame_equal(two.frame, three.frame, check_exact=True)
    assert two.metrics == three.metrics


@pytest.mark.parametrize("identifier", ["TypesFeedthrough", "Fmi3Types", *PLANT])
def test_fmpy_and_cosim_agree_on_each_fmi3_fmu_alone(fmi3_fmus, identifier):
    """fmpy's simulate_fmu and `cosim run model.fmu` on the DefaultExperiment (1 s in 1 ms steps, default
    inputs): the same Float64 outputs, to 1e-12 relative. Not bit for bit: fmpy steps by differences of
    grid points (t_(k+1) - t_k, which differ from 1 ms in the last bits), cosim by exactly 1 ms, so the
    FMU's equal substeps differ in their last bits."""
    path = fmi3_fmus[identifier]
    md = read_model_description(path)
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Float64" and not v.shape]
    reference = simulate_fmu(path, output=names)
    frame = cosim.run(path, write_files=False).frame
    assert np.allclose(frame.index.to_numpy(), reference["time"], rtol=0, atol=1e-12)
    for name in names:
        ours, theirs = frame[f"{identifier}.{name}"].to_numpy(), reference[name]
        scale = max(1.0, float(np.max(np.abs(theirs))))
        assert np.max(np.abs(ours - theirs)) <= 1e-12 * scale, name
    if identifier == "TypesFeedthrough":
        assert np.max(np.abs(reference["x_out"] - np.exp(-reference["time"]))) <= 1e-12


# ---- the variable-table syntax of FMI 3.0 -------------------------------------------------------------------


def test_the_table_generates_c_of_every_fmi3_type_and_array(tmp_path):
    table = load_table(write_table(tmp_path / "t", [
        {"name": "m", "causality": "parameter", "unit": "", "dimensions": [2, 2], "start": [[1, 2], [3, 4]],
         "description": "d"},
        {"name": "v", "type": "Int16", "causality": "input", "dimensions": [3], "start": -5, "description": "d"},
        {"name": "f", "type": "Float32", "causality": "input", "unit": "m", "start": 0.1, "description": "d"},
        {"name": "i", "type": "Int64", "causality": "parameter", "start": -2**63, "description": "d"},
        {"name": "u", "type": "UInt64", "causality": "parameter", "start": 2**63 - 1, "description": "d"},
        {"name": "b", "type": "Binary", "causality": "input", "start": "00Ff", "description": "d"},
        {"name": "e", "type": "Binary", "causality": "output", "description": "d"},
        {"name": "k", "type": "Boolean", "causality": "input", "dimensions": [2], "start": [True, False],
         "description": "d"},
    ], fmi=[3]))
    m, v = table.variables[:2]
    assert (m.start, m.size, v.start) == ([1, 2, 3, 4], 4, [-5, -5, -5])  # flattened; one for all
    header = generate_header(table, "{token}")
    assert "    double m[2][2]; /* parameter: d */" in header and "    int16_t v[3]; /* Int16: input: d */" in header
    assert "    FwBinary b; /* Binary: input: d */" in header and "#include <stdint.h>" in header
    source = generate_table_source(table)
    assert "static const double fw_start_m[4] = {1.0, 2.0, 3.0, 4.0};" in source
    assert "static const int16_t fw_start_v[3] = {-5, -5, -5};" in source
    assert "static const float fw_start_f[1] = {0.1f};" in source
    assert "static const int64_t fw_start_i[1] = {(-INT64_C(9223372036854775807) - 1)};" in source
    assert "static const uint64_t fw_start_u[1] = {UINT64_C(9223372036854775807)};" in source
    assert "static const unsigned char fw_bytes_b[2] = {0x00, 0xff};" in source
    rows = {line.split('"')[1]: line for line in source.splitlines() if line.startswith("    {")}
    assert rows["m"].endswith(", 4, fw_start_m},") and rows["e"].endswith(", 1, NULL},")
    assert "TYPE_FLOAT32" in rows["f"] and "TYPE_BINARY" in rows["b"]
    with pytest.raises(BuildError, match="exists in FMI 3.0 only: the model must say"):
        load_table(write_table(tmp_path / "two", [
            {"name": "f", "type": "Float32", "causality": "input", "unit": "", "start": 0.0, "description": "d"}],
            fmi=[2, 3]))


@pytest.mark.parametrize("row, message", [
    ({"type": "Int8", "start": 300}, "start 300 is out of the range [-128, 127] of Int8"),
    ({"type": "UInt32", "start": -1}, "out of the range [0, 4294967295] of UInt32"),
    ({"type": "Int16", "start": 1.5}, "the start value must be an integer (type Int16)"),
    ({"type": "Float32", "unit": "", "start": 1e39}, "is not a finite Float32"),
    ({"type": "Float32"}, "a Float32 needs a unit"),
    ({"type": "Binary", "start": "abc"}, "a string of hex digits, two per byte"),
    ({"type": "Binary", "start": 1}, "the start value of a Binary is a string of hex digits"),
    ({"type": "String", "dimensions": [2], "start": "a"}, "an array is of a float, integer or Boolean type"),
    ({"unit": "", "dimensions": [2, 2], "start": [1.0, 2.0, 3.0]}, "3 start values for 4 elements [2, 2]"),
    ({"unit": "", "dimensions": [0], "start": 1.0}, "dimensions must be a list of positive integers"),
    ({"unit": "", "dimensions": [2], "start": 1.0, "state": True, "causality": "local", "initial": "exact"},
     "an array cannot be a state"),
    ({"unit": "", "start": [1.0, 2.0]}, "a list of start values needs dimensions"),
    ({"type": "UInt8", "variability": "continuous", "start": 1}, "only a Real or Float32 can be continuous"),
    ({"type": "Int8", "start": 0, "max": 1000}, "max: start 1000 is out of the range"),
    ({"name": "time", "unit": "s", "start": 0.0}, "'time' is the name of FMI 3.0's independent variable"),
])
def test_the_table_refuses_fmi3_values_the_types_cannot_carry(tmp_path, row, message):
    merged = {"name": "v", "causality": "input", "description": "d", **row}
    with pytest.raises(BuildError, match=re.escape(message)):
        load_table(write_table(tmp_path / "t", [merged], fmi=[3]))


def test_the_table_refuses_unknown_fmi_versions(tmp_path):
    for fmi in ([4], [], [3, 3]):
        with pytest.raises(BuildError, match=r"\[model\] fmi must list the FMI versions"):
            load_table(write_table(tmp_path / "t", [], fmi=fmi))


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
