"""`cosim build` and `cosim validate`: real FMUs from a real toolchain, sources inside, rebuilt only
when the sources change; model sets discovered from their variable tables; the domain-neutral test
models of tests/models/ against the analytic damped oscillator."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.build import build_platform_binary
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu

from conftest import fmu
from cosim import cli
from cosim.fmu_build import (
    FMU_DIR, MODELS_SRC, ROOT, TEST_FMU_DIR, TEST_MODELS, BuildError, build_fmu, default_out_dir, ensure_built,
    generate_header, load_table, model_folders, model_identifiers, source_hash,
)

PLANT_MODELS = ["CablePlant", "GearTrain", "ServoMotor"]
TEST_MODEL_IDS = ["Mass", "SpringDamper", "TypesFeedthrough", "UnilateralSpring"]

# Mass and SpringDamper defaults (tests/models/*/variables.toml): m 1 kg, k 100 N/m, d 1 N.s/m, x0 0.1 m
M, K, D, X0 = 1.0, 100.0, 1.0, 0.1
OMEGA0 = (K / M) ** 0.5            # 10 rad/s
ZETA = D / (2.0 * (K * M) ** 0.5)  # 0.05


def damped_oscillator(t):
    """x(t) of the oscillator released at rest from X0 (underdamped)."""
    omega_d = OMEGA0 * np.sqrt(1.0 - ZETA**2)
    return X0 * np.exp(-ZETA * OMEGA0 * t) * (
        np.cos(omega_d * t) + ZETA / np.sqrt(1.0 - ZETA**2) * np.sin(omega_d * t))


def test_validate_reports_no_problems_for_the_three_fmus(plant_fmus):
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "validate"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for identifier in model_identifiers():
        assert f"{identifier}.fmu: no problems" in proc.stdout


def test_validate_reports_a_broken_fmu(tmp_path, capsys):
    """The command in this process (the one above runs it as a user does)."""
    broken = tmp_path / "Broken.fmu"
    broken.write_bytes(b"not a zip")
    assert cli.main(["validate", str(broken)]) == 1
    assert "problem" in capsys.readouterr().out


def test_fmus_carry_their_sources_and_rebuild_from_them(tmp_path):
    """A source FMU: delete its binary, compile the sources it carries with fmpy, same results."""
    for identifier in model_identifiers():
        names = zipfile.ZipFile(fmu(identifier)).namelist()
        for source in ("sources/fmu_framework.c", "sources/fmu_access.c", "sources/model.c", "sources/model_table.c",
                       "sources/model_variables.h", "sources/fmu_framework.h"):
            assert source in names, (identifier, source)
        assert any(n.startswith("binaries/linux64/") for n in names)
        assert any(n.endswith(".mo") for n in names)  # the specification travels with it
    path = fmu("ServoMotor")
    unzipped = tmp_path / "ServoMotor"
    extract(path, unzipped)
    shutil.rmtree(unzipped / "binaries")
    build_platform_binary(unzipped, cmake_options={"CMAKE_C_STANDARD:STRING": "99",
                                                   "CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipped)
    shutil.move(str(rebuilt.with_suffix(".zip")), rebuilt)
    kwargs = dict(stop_time=0.01, output_interval=1e-4, start_values={"u": 5.0, "w": 10.0}, output=["i"])
    assert np.array_equal(simulate_fmu(str(rebuilt), **kwargs)["i"], simulate_fmu(path, **kwargs)["i"])
    shutil.rmtree(unzipped)


def test_build_is_skipped_when_sources_are_unchanged(tmp_path, reused_builds):
    messages = []
    ensure_built(["ServoMotor"], out_dir=tmp_path, log=messages.append)
    assert messages == ["building ServoMotor.fmu from models_src/servo_motor/"]
    ensure_built(["ServoMotor"], out_dir=tmp_path, log=messages.append)
    assert len(messages) == 1  # up to date: nothing rebuilt
    (tmp_path / "ServoMotor.fmu").unlink()
    ensure_built(["ServoMotor"], out_dir=tmp_path, log=messages.append)
    assert len(messages) == 2  # a missing FMU is rebuilt
    assert reused_builds == [(MODELS_SRC / "servo_motor", tmp_path, 2)] * 2
    assert (tmp_path / "ServoMotor.fmu").is_file()
    hashes = {source_hash(folder) for folder in [*model_folders().values(), *model_folders(TEST_MODELS).values()]}
    assert len(hashes) == 8


def test_model_sets_are_discovered_from_their_variable_tables(tmp_path):
    assert model_identifiers() == PLANT_MODELS  # the framework folder has no variable table
    assert model_folders() == {"CablePlant": MODELS_SRC / "cable_plant", "GearTrain": MODELS_SRC / "gear_train",
                               "ServoMotor": MODELS_SRC / "servo_motor"}
    assert model_folders(TEST_MODELS) == {"Fmi3Types": TEST_MODELS / "fmi3_types", "Mass": TEST_MODELS / "mass",
                                          "SpringDamper": TEST_MODELS / "spring_damper",
                                          "TypesFeedthrough": TEST_MODELS / "types_feedthrough",
                                          "UnilateralSpring": TEST_MODELS / "unilateral_spring"}
    assert model_identifiers(TEST_MODELS, fmi_version=2) == TEST_MODEL_IDS  # Fmi3Types is FMI 3.0 only
    assert model_identifiers(TEST_MODELS, fmi_version=3) == ["Fmi3Types", *TEST_MODEL_IDS]
    assert default_out_dir() == FMU_DIR == ROOT / "fmus"
    assert default_out_dir(TEST_MODELS) == TEST_FMU_DIR == ROOT / "build" / "test_fmus"
    other = default_out_dir(tmp_path)
    assert other.parent == ROOT / "build" / "fmus" and other.name.startswith(tmp_path.name)
    with pytest.raises(BuildError, match=r"unknown model \['Mass'\]; the models of models_src/ are "
                                         r"\['CablePlant', 'GearTrain', 'ServoMotor'\]"):
        ensure_built(["Mass"], out_dir=tmp_path)
    with pytest.raises(BuildError, match=r"\['Fmi3Types', 'Mass', 'SpringDamper', 'TypesFeedthrough', "
                                         r"'UnilateralSpring'\]"):
        ensure_built(["ServoMotor"], out_dir=tmp_path, source_dir=TEST_MODELS)
    # a set of one's own: any folder of model folders; two folders with one identifier are an error
    own = tmp_path / "set"
    shutil.copytree(TEST_MODELS / "mass", own / "point_mass")
    assert model_folders(own) == {"Mass": own / "point_mass"}
    assert source_hash(own / "point_mass") != source_hash(TEST_MODELS / "mass")  # same files, another set
    messages = []
    (path,) = ensure_built(source_dir=own, out_dir=tmp_path / "out", log=messages.append)
    assert path == tmp_path / "out" / "Mass.fmu" and path.is_file()
    assert messages == [f"building Mass.fmu from {own / 'point_mass'}/"]  # outside the repository: absolute
    shutil.copytree(TEST_MODELS / "mass", own / "mass_again")
    with pytest.raises(BuildError, match="identifier 'Mass' is also the model of"):
        model_folders(own)
    with pytest.raises(BuildError, match="no such model source directory"):
        model_folders(tmp_path / "missing")


def test_the_hook_model_on_call_is_optional_and_declared_in_the_table(tmp_path):
    """model.c defines model_on_call exactly when variables.toml says [model] on_call = true, which the
    header passes on to the framework (MODEL_ON_CALL); either without the other is refused before
    anything is compiled."""
    assert "#define MODEL_ON_CALL 1 " in generate_header(load_table(TEST_MODELS / "types_feedthrough"), "{t}")
    assert "#define MODEL_ON_CALL 0 " in generate_header(load_table(MODELS_SRC / "servo_motor"), "{t}")
    folder = tmp_path / "set" / "mass"
    shutil.copytree(TEST_MODELS / "mass", folder)
    model_c, table = folder / "model.c", folder / "variables.toml"
    original = model_c.read_text()
    model_c.write_text(original + "\nFwStatus model_on_call(ModelInstance *m, FwCall call, const char *function,\n"
                       "                       const VariableInfo *variable) {\n    return FW_OK;\n}\n")
    with pytest.raises(BuildError, match=r"model\.c defines model_on_call, but variables\.toml does not say "
                                         r"\[model\] on_call = true"):
        build_fmu(folder, tmp_path / "out")
    model_c.write_text(original)
    table.write_text(table.read_text().replace("[model]\n", "[model]\non_call = true\n", 1))
    with pytest.raises(BuildError, match=r"says \[model\] on_call = true, but model\.c defines no model_on_call"):
        build_fmu(folder, tmp_path / "out")
    table.write_text(table.read_text().replace("on_call = true", 'on_call = "yes"'))
    with pytest.raises(BuildError, match=r"\[model\] on_call must be true or false, got 'yes'"):
        load_table(folder)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_the_hook_model_exact_step_is_optional_and_declared_by_the_solver_method(tmp_path):
    """model.c defines model_exact_step exactly when variables.toml says [solver] method = "exact", which
    the header passes on (MODEL_EXACT_STEP) and which lets solver_method declare 3; either without the other
    is refused before anything is compiled, and so is a method the framework does not know."""
    motor = load_table(MODELS_SRC / "servo_motor")
    assert "#define MODEL_EXACT_STEP 1 " in generate_header(motor, "{t}")
    assert next(v for v in motor.variables if v.name == "solver_method").max == 3
    gear = load_table(MODELS_SRC / "gear_train")
    assert "#define MODEL_EXACT_STEP 0 " in generate_header(gear, "{t}")
    assert next(v for v in gear.variables if v.name == "solver_method").max == 2
    folder = tmp_path / "set" / "mass"
    shutil.copytree(TEST_MODELS / "mass", folder)
    model_c, table = folder / "model.c", folder / "variables.toml"
    original, original_table = model_c.read_text(), table.read_text()
    model_c.write_text(original + "\nint model_exact_step(ModelInstance *m, double t, double h, double *x) {\n"
                       "    return 1;\n}\n")
    with pytest.raises(BuildError, match=r"model\.c defines model_exact_step, but variables\.toml does not say "
                                         r"\[solver\] method = \"exact\""):
        build_fmu(folder, tmp_path / "out")
    model_c.write_text(original)
    assert 'method = "rk4"' in original_table
    table.write_text(original_table.replace('method = "rk4"', 'method = "exact"'))
    with pytest.raises(BuildError, match=r"says \[solver\] method = \"exact\", but model\.c defines no "
                                         r"model_exact_step"):
        build_fmu(folder, tmp_path / "out")
    table.write_text(table.read_text().replace('method = "exact"', 'method = "euler"'))
    with pytest.raises(BuildError, match=r"\[solver\] method must be one of 'rk4', 'sdirk3', 'exact', got 'euler'"):
        load_table(folder)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_test_models_build_into_their_own_folder_and_validate(test_fmus):
    assert sorted(test_fmus) == TEST_MODEL_IDS
    messages = []
    paths = ensure_built(source_dir=TEST_MODELS, log=messages.append)
    assert paths == [TEST_FMU_DIR / f"{identifier}.fmu" for identifier in TEST_MODEL_IDS]
    assert messages == []  # the session fixture built them: up to date
    assert [str(p) for p in paths] == [test_fmus[i] for i in TEST_MODEL_IDS]
    for identifier, path in test_fmus.items():
        assert validate_fmu(path) == [], identifier
        md = read_model_description(path)
        names = {v.name: v for v in md.modelVariables}
        assert md.coSimulation.modelIdentifier == identifier
        names_in_zip = zipfile.ZipFile(path).namelist()
        assert f"documentation/{identifier}.mo" in names_in_zip and "sources/model.c" in names_in_zip
        if identifier == "SpringDamper":  # no states; f feeds through from both inputs
            (out,) = md.outputs
            assert out.variable.name == "f" and {d.name for d in out.dependencies} == {"x", "v"}
            assert (names["k"].unit, names["d"].unit) == ("N/m", "N.s/m")
        elif identifier == "UnilateralSpring":  # no states; both outputs feed through from x only
            assert {o.variable.name for o in md.outputs} == {"f", "contact_stiffness"}
            assert all({d.name for d in o.dependencies} == {"x"} for o in md.outputs)
            assert names["stiffness_scale"].variability == "tunable"
        elif identifier == "TypesFeedthrough":  # every type: tests/test_types_fmu.py
            assert {v.type for v in md.modelVariables} == {"Real", "Integer", "Boolean", "String", "Enumeration"}
        else:  # the two outputs are the states: no feed-through
            assert {o.variable.name for o in md.outputs} == {"x", "v"}
            assert all(not o.dependencies for o in md.outputs)
            assert (names["f"].unit, names["m"].unit, names["solver_step"].start) == ("N", "kg", "0.0001")


class _Slave:
    """One test FMU instantiated by hand with fmpy's FMU2Slave and called through its raw FMI
    functions with preallocated ctypes arrays. The logger is our own callback, alive for the
    instance's whole life (see docs/design.md, "Known toolchain facts")."""

    def __init__(self, path: str, unzipdir, messages: list[str]):
        md = read_model_description(path)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self._logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, category, message: messages.append(message.decode()))
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        self._callbacks = callbacks
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, unzipdir),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=md.modelName)
        self.slave.instantiate(callbacks=callbacks)

    def refs(self, *names: str):
        return (ctypes.c_uint * len(names))(*(self.vr[n] for n in names))


def test_coupled_test_models_match_the_analytic_damped_oscillator(test_fmus, tmp_path):
    """SpringDamper.f -> Mass.f, Mass.x, v -> SpringDamper.x, v by a hand-written Gauss-Seidel loop.

    With the force held over each macro step H (zero-order hold) the spring acts on the average with
    a delay of H/2, which takes k H/2 from the damping d: the envelope error grows like
    x0 (k H / 4 m) t exp(-zeta omega0 t), 1.9e-3 x0 at t = 2 s for H = 1e-4 s and 3.7e-4 x0 for the
    H = 2e-5 s used here (Mass integrates a held force exactly, so this is the whole error)."""
    H, stop = 2e-5, 2.0
    messages: list[str] = []
    mass = _Slave(test_fmus["Mass"], tmp_path / "Mass", messages)
    spring = _Slave(test_fmus["SpringDamper"], tmp_path / "SpringDamper", messages)
    try:
        for s in (mass.slave, spring.slave):
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
        m, c = mass.slave, spring.slave
        mf, mxv, sxv, sf = mass.refs("f"), mass.refs("x", "v"), spring.refs("x", "v"), spring.refs("f")
        f, xv = (ctypes.c_double * 1)(), (ctypes.c_double * 2)()
        n = int(round(stop / H))
        x = np.empty(n + 1)
        m.fmi2GetReal(m.component, mxv, 2, xv)  # x0, v0 after initialization
        x[0] = xv[0]
        c.fmi2SetReal(c.component, sxv, 2, xv)
        c.fmi2GetReal(c.component, sf, 1, f)    # feed-through in step mode: f(x0, v0)
        assert f[0] == pytest.approx(-K * X0)
        for k in range(n):
            t = k * H
            m.fmi2SetReal(m.component, mf, 1, f)
            m.fmi2DoStep(m.component, t, H, 1)
            m.fmi2GetReal(m.component, mxv, 2, xv)
            c.fmi2SetReal(c.component, sxv, 2, xv)
            c.fmi2DoStep(c.component, t, H, 1)
            c.fmi2GetReal(c.component, sf, 1, f)
            x[k + 1] = xv[0]
        for s in (m, c):
            s.terminate()
    finally:
        mass.slave.freeInstance()
        spring.slave.freeInstance()
        shutil.rmtree(tmp_path / "Mass", ignore_errors=True)
        shutil.rmtree(tmp_path / "SpringDamper", ignore_errors=True)
    assert messages == []
    time = np.arange(n + 1) * H
    error = np.max(np.abs(x - damped_oscillator(time))) / X0
    assert error <= 1e-3
    assert error > 1e-5  # the coupling error is there and of the expected order: the loop really couples


def test_test_models_modelica_specification_is_the_damped_oscillator():
    """tests/models/DampedOscillator.mo composes Mass.mo and SpringDamper.mo; rumoca simulates it."""
    import rumoca

    roots = [str(TEST_MODELS)] + [str(folder) for folder in model_folders(TEST_MODELS).values()]
    compiled = rumoca.Session(roots=roots).loads("model H DampedOscillator osc; end H;", model="H")
    result = compiled.simulate((0.0, 2.0), dt=1e-3, config=rumoca.SimConfig(rtol=1e-10, atol=1e-12))
    time = np.asarray(result.time, dtype=float)
    assert np.max(np.abs(np.asarray(result["osc.mass.x"]) - damped_oscillator(time))) <= 1e-6 * X0
    assert np.allclose(np.asarray(result["osc.spring.f"]),
                       -(K * np.asarray(result["osc.mass.x"]) + D * np.asarray(result["osc.mass.v"])))
