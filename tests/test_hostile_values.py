"""Every value is checked where it enters (issue 13): the range a plant model declares is the range its
FMU accepts, an RK4 substep beyond its stability limit is refused by the FMU, hostile values in a
scenario, an override, an event, a profile, a file or an option are refused with file, key and line
(exit 2 at the command line), and the plausibility bounds a structure declares."""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

import cosim
from cosim import cli
from cosim.checks import ScenarioError
from cosim.system import Bound
from conftest import fmu

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = (ROOT / "scenarios" / "default.toml").read_text()
SHORT = DEFAULT.replace("stop = 2.0", "stop = 0.1")
UNDECIMATED = SHORT.replace("decimation = 1\n", "")  # [record] without its decimation
COMPONENTS = {"ServoMotor": "motor", "GearTrain": "gear", "CablePlant": "cable"}  # in scenarios/default.toml


def write(tmp_path: Path, text: str, name: str = "hostile.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def refusal(source, overrides=None) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        cosim.load(source, overrides)
    return info.value


# ---- the range a plant model declares is the range its FMU accepts --------------------------------


def declared_bounds() -> list[tuple[str, str, str, float]]:
    """(model, parameter, 'min' or 'max', value) of every finite min and max a plant parameter
    declares in its modelDescription.xml (read by fmpy, independently of cosim)."""
    rows = []
    for model in COMPONENTS:
        for v in read_model_description(fmu(model)).modelVariables:
            if v.causality != "parameter" or v.type not in ("Real", "Integer"):
                continue
            for side in ("min", "max"):
                text = getattr(v, side)
                if text is not None and math.isfinite(float(text)):
                    rows.append((model, v.name, side, int(text) if v.type == "Integer" else float(text)))
    return rows


# A bound whose other parameters must move with it, because model.c checks them together (the steel
# core thinner than the conductor, a strand no thicker than the core, an outer strand thinner than the
# conductor's radius, the conductor's offset inside its insulation and below its radius): each partner goes to its own
# declared bound, named here.
PARTNERS = {
    ("CablePlant", "conductor_diameter", "min"): {"steel_core_diameter": "min", "steel_strand_diameter": "min",
                                                  "aluminium_strand_diameter": "min"},
    ("CablePlant", "aluminium_strand_diameter", "max"): {"conductor_diameter": "max"},
    ("CablePlant", "eccentricity", "max"): {"insulation_thickness": "max", "conductor_diameter": "max"},
    ("CablePlant", "steel_core_diameter", "min"): {"steel_strand_diameter": "min"},
    ("CablePlant", "steel_core_diameter", "max"): {"conductor_diameter": "max"},
    ("CablePlant", "steel_strand_diameter", "max"): {"steel_core_diameter": "max", "conductor_diameter": "max"},
}


def just_outside(value, side: str):
    """The nearest value beyond a declared bound: the next float (an integer: the next integer)."""
    if isinstance(value, int):
        return value - 1 if side == "min" else value + 1
    return math.nextafter(value, -math.inf if side == "min" else math.inf)


BOUNDS = declared_bounds()


def test_every_plant_model_declares_ranges():
    declared = {(model, name) for model, name, _, _ in BOUNDS}
    # the generated solver parameters and the physical ones alike; a vanished table would check nothing
    for model in COMPONENTS:
        assert {(model, "solver_step"), (model, "solver_method")} <= declared
    assert len(declared) > 60
    # a parameter the FMU refuses at 0 declares no min of 0 (an FMI min is inclusive)
    for model, name, side, value in BOUNDS:
        assert not (name in ("R", "L", "insulation_thickness", "stiffness_scale") and side == "min" and value == 0)


@pytest.mark.parametrize("model, name, side, value", BOUNDS, ids=[f"{m}.{n}.{s}" for m, n, s, _ in BOUNDS])
def test_a_declared_bound_is_accepted_and_the_next_value_refused(fmu_instance, model, name, side, value):
    declared = {(m, n, s): v for m, n, s, v in BOUNDS}
    partners = {other: declared[(model, other, other_side)]
                for other, other_side in PARTNERS.get((model, name, side), {}).items()}
    # the FMU accepts the bound: it initializes and takes one macro step with finite outputs
    instance = fmu_instance(model, initialize=False)
    failed, messages = instance.initialization_errors({name: value, **partners})
    assert not failed, f"{model}.{name} = {value!r} (its declared {side}) is refused: {messages}"
    instance.step(1e-3)
    assert all(math.isfinite(x) for x in instance.outputs()), (name, value, instance.outputs())
    outside = just_outside(value, side)
    # cosim refuses the next value when the scenario is read, before anything is instantiated ...
    err = refusal(ROOT / "scenarios" / "default.toml", {f"{COMPONENTS[model]}.{name}": outside, **{
        f"{COMPONENTS[model]}.{other}": v for other, v in partners.items()}})
    assert err.key == f"components.{COMPONENTS[model]}.parameters.{name}", str(err)
    assert "outside the declared range" in str(err)
    # ... and so does the FMU, naming the variable: the table's C check is the declaration
    failed, messages = fmu_instance(model, initialize=False).initialization_errors({name: outside, **partners})
    assert failed and any(f"'{name}'" in m for m in messages), messages


def test_an_override_outside_the_declared_range_instantiates_nothing(monkeypatch, tmp_path):
    import fmpy
    import fmpy.fmi2

    def never(*args, **kwargs):
        raise AssertionError("an FMU was extracted or instantiated for a scenario that is refused")

    monkeypatch.setattr(fmpy, "extract", never)
    monkeypatch.setattr(fmpy.fmi2.FMU2Slave, "instantiate", never)
    for override in ({"motor.R": 0.0}, {"cable.stiffness_scale": 0.0}, {"cable.nu_insulation": 0.5},
                     {"gear.eta_gear": 1.5}, {"gear.encoder_counts": 0}, {"motor.solver_step": 0.0},
                     {"cable.insulation_thickness": 0.0}):
        with pytest.raises(ScenarioError, match="outside the declared range"):
            cosim.run(write(tmp_path, SHORT), override, write_files=False)
    assert cli.main(["run", str(write(tmp_path, SHORT)), "--set", "motor.R=0", "-o", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


# ---- an explicit solver's stability limit is refused by the FMU ------------------------------------

R, L = 2.18, 0.238e-3  # the motor's datasheet numbers (docs/design.md motor row)
RK4_REAL_LIMIT = 2.785293563405282  # where |1 + z + z^2/2 + z^3/6 + z^4/24| = 1 on the negative real axis


def test_a_motor_substep_beyond_rk4_stability_is_refused_with_the_reason(fmu_instance):
    limit = RK4_REAL_LIMIT * L / R  # 0.30 ms
    failed, messages = fmu_instance("ServoMotor", initialize=False).initialization_errors(
        {"solver_method": 1, "solver_step": 1e-3})
    assert failed, "a 1 ms RK4 substep diverged to i = -2e97 A: it must be refused"
    message = next(m for m in messages if "'solver_step'" in m)
    assert "unstable" in message and f"{limit:g}" in message and "SDIRK3" in message, message
    # just below the limit it is stable: the current settles to (u - k_emf w) / R
    stable = fmu_instance("ServoMotor", solver_method=1, solver_step=0.99 * limit, u=5.0, w=100.0)
    stable.step(1e-3, 20)
    assert stable.get("i") == pytest.approx((5.0 - 23.4e-3 * 100.0) / R, rel=1e-6)


def test_the_implicit_solver_has_no_substep_limit(fmu_instance):
    motor = fmu_instance("ServoMotor", solver_step=1e-3, solver_method=2, u=5.0, w=100.0)
    motor.step(1e-3, 20)
    assert motor.get("i") == pytest.approx((5.0 - 23.4e-3 * 100.0) / R, rel=1e-6)
    # nor has the exact step (the default), which does not use solver_step: the RK4 limit is RK4's alone
    exact = fmu_instance("ServoMotor", solver_step=1e-3, u=5.0, w=100.0)
    exact.step(1e-3, 20)
    assert exact.get("i") == pytest.approx((5.0 - 23.4e-3 * 100.0) / R, rel=1e-12)


def test_the_compliant_mesh_under_rk4_is_refused_beyond_its_stability(fmu_instance):
    failed, messages = fmu_instance("GearTrain", initialize=False).initialization_errors(
        {"mesh_model": 2, "solver_method": 1})
    assert failed and any("'solver_step'" in m and "mesh mode" in m for m in messages), messages
    gear = fmu_instance("GearTrain", mesh_model=2, solver_method=1, solver_step=1e-5, tau=0.01)
    gear.step(1e-3, 10)
    assert all(math.isfinite(x) for x in gear.outputs())
    # the quasi-static mesh has no mode: RK4 at the default substep is accepted
    fmu_instance("GearTrain", solver_method=1)


# ---- hostile values in a scenario, an override, an event, a profile ---------------------------------

PID = SHORT.replace('block = "position_feed"', 'block = "pid_force"').replace(
    "parameters = { feed_speed = 2e-3, target_position = 2.6e-3 }", "")


def reference(body: str) -> str:
    return PID + f'\n[reference]\ntarget = "controller.f_ref"\n{body}\n'


def event(body: str) -> str:
    return SHORT + f"\n[[events]]\n{body}\n"


@pytest.mark.parametrize("text, overrides, key, expected", [
    # [simulation]: a step the run's float64 times cannot resolve
    (SHORT, {"simulation.stop": 1e300}, "simulation.step", "too short for times up to 1e+300 s"),
    (SHORT, {"simulation.step": 1e-300}, "simulation.step", "too short for times up to 0.1 s"),
    (SHORT, {"simulation.extrapolation": 1.0}, "simulation.extrapolation", "expected 0 (hold)"),
    # a block samples on the macro-step grid
    (SHORT, {"controller.sample_period": 1.5e-3}, "components.controller.parameters.sample_period",
     "not a whole number of macro steps of 0.001 s"),
    (SHORT, {"controller.sample_period": 5e-4}, "components.controller.parameters.sample_period", "whole number"),
    # [record] sample_period: the decimation as a time
    (UNDECIMATED, {"record.sample_period": 1.5e-3}, "record.sample_period", "not a whole number of macro steps"),
    (SHORT, {"record.sample_period": 2e-3}, "record.sample_period", "either 'decimation'"),
    (UNDECIMATED, {"record.sample_period": float("nan")}, "record.sample_period", "finite"),
    (UNDECIMATED, {"record.sample_period": -1e-3}, "record.sample_period", "> 0"),
    # top-level strings and the output folder
    (SHORT.replace('title = "', 'title = 5\ndescription = "'), None, "title", "expected a quoted string"),
    (SHORT, {"output.folder": ""}, "output.folder", "expected a folder path"),
    # events
    (event('time = 0.05\nset = "cable.stiffness_scale"\nvalue = 0.0'), None, "events[0].value",
     "outside the declared range"),
    (event('time = nan\nset = "cable.stiffness_scale"\nvalue = 2.0'), None, "events[0].time", "finite"),
    (event('time = 0.05\nset = "cable.stiffness_scale"\nvalue = inf'), None, "events[0].value", "finite"),
    (event('when = "cable.f > 1e999"\nset = "cable.stiffness_scale"\nvalue = 2.0'), None, "events[0].when",
     "not a finite float64 number"),
    (event('when = "cable.f > ' + "9" * 400 + '"\nset = "cable.stiffness_scale"\nvalue = 2.0'), None,
     "events[0].when", "not a finite float64 number"),
    # reference profiles
    (reference('kind = "piecewise"\ntimes = [0.0, 1.0]\nvalues = [1.0, "2"]'), None, "reference.values",
     "item 2 is '2'"),
    (reference('kind = "piecewise"\ntimes = [0.0, true]\nvalues = [1.0, 2.0]'), None, "reference.times",
     "item 2 is True"),
    (reference('kind = "piecewise"\ntimes = 1.0\nvalues = 2.0'), None, "reference.times", "a list of numbers"),
    (reference('kind = "ramp"\ninitial = 0.0\nslope = 1e308'), {"simulation.stop": 2.0}, "reference",
     "reaches inf at t = 2 s"),
    (reference('kind = "sine"\noffset = 1e308\namplitude = 1e308\nfrequency = 1.0'), None, "reference.amplitude",
     "must stay finite"),
    (reference('kind = "sine"\noffset = 0.0\namplitude = 1.0\nfrequency = -1.0'), None, "reference.frequency",
     ">= 0"),
    (reference('kind = "csv"\nfile = 5\ntime_column = "t"\nvalue_column = "v"'), None, "reference.file",
     "expected a quoted string"),
])
def test_hostile_values_are_refused_where_they_enter(tmp_path, text, overrides, key, expected):
    path = write(tmp_path, text)
    err = refusal(path, overrides)
    assert err.key == key and expected in str(err), str(err)
    assert str(err).startswith(str(path))


def test_a_reference_csv_with_text_names_its_row(tmp_path):
    (tmp_path / "profile.csv").write_text("t,v\n0,1\n1,abc\n")
    err = refusal(write(tmp_path, reference('kind = "csv"\nfile = "profile.csv"\ntime_column = "t"\n'
                                            'value_column = "v"')))
    assert err.key == "reference.value_column" and "row 2 is 'abc'" in str(err), str(err)


def test_record_sample_period_is_a_decimation_and_a_long_one_is_warned(tmp_path):
    assert cosim.load(write(tmp_path, UNDECIMATED), {"record.sample_period": 5e-3}).settings.decimation == 5
    with pytest.warns(UserWarning, match="only the first row"):
        structure = cosim.load(write(tmp_path, SHORT), {"record.decimation": 1000})
    assert any("only the first row" in w for w in structure.warnings)


# ---- files and paths -------------------------------------------------------------------------------


def test_a_scenario_file_that_is_not_utf8_is_named_with_its_line(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(SHORT.replace("Position-controlled", "Positi\xf3n-controlled").encode("latin-1"))
    err = refusal(path)
    title = next(k + 1 for k, line in enumerate(SHORT.splitlines()) if line.startswith("title"))
    assert err.file == str(path) and err.line == title and "not UTF-8" in str(err), str(err)
    assert cli.main(["run", str(path), "-o", str(tmp_path / "out")]) == 2


@pytest.mark.parametrize("name", ["scenarios/missing.tom", "scenarios/missing.toml", "missing", "no such dir/x"])
def test_a_path_that_does_not_exist_is_no_such_scenario_file(name):
    err = refusal(name)
    assert err.file == name and "no such scenario file" in str(err), str(err)


def test_a_folder_or_a_file_without_extension(tmp_path, capsys):
    assert "is a folder, not a scenario file" in str(refusal(str(tmp_path)))
    plain = write(tmp_path, SHORT, "scenario_without_extension")
    assert cosim.load(str(plain)).settings.stop == 0.1  # read as the file it names, not as TOML text
    assert cli.main(["run", str(tmp_path / "missing.tom")]) == 2
    assert "no such scenario file" in capsys.readouterr().err


def test_an_fmu_declaring_min_above_max_is_refused(tmp_path):
    broken = tmp_path / "Broken.fmu"
    with zipfile.ZipFile(fmu("ServoMotor")) as source, zipfile.ZipFile(broken, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                assert text.count('min="0.001"') == 1  # R's
                data = text.replace('min="0.001"', 'min="5" max="1"').encode()
            target.writestr(item, data)
    err = refusal(write(tmp_path, SHORT.replace('fmu = "ServoMotor"', f'fmu = "{broken}"')))
    assert err.key == "components.motor.fmu" and "not a range" in str(err), str(err)


# ---- command-line options --------------------------------------------------------------------------


@pytest.mark.parametrize("argv", [["sweep", "scenarios/insulation_sweep.toml", "-j", "-1"],
                                  ["sweep", "scenarios/insulation_sweep.toml", "-j", "0"],
                                  ["compare", "scenarios/full_operation.toml", "-j", "0"],
                                  ["compare", "scenarios/full_operation.toml", "-j", "two"]])
def test_a_worker_count_below_one_is_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "-j/--workers" in err and ("at least 1 worker" in err or "whole number" in err), err
    assert "Traceback" not in err


def test_an_empty_output_path_is_refused_by_the_parser(tmp_path, capsys):
    for argv in (["run", str(write(tmp_path, SHORT)), "-o", ""], ["export-ssp", "scenarios/open_loop.toml", "-o", " "]):
        with pytest.raises(SystemExit) as info:
            cli.main(argv)
        assert info.value.code == 2 and "expected a path, got an empty string" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [tmp_path / "hostile.toml"]  # nothing written


# ---- plausibility bounds: the declaration side -----------------------------------------------------


def test_the_plant_outputs_declare_the_ranges_their_equations_keep():
    bounds = cosim.load(ROOT / "scenarios" / "default.toml").bounds
    origin = "declared by CablePlant.fmu"
    assert bounds["cable.f"] == Bound(0.0, math.inf, origin)  # no adhesion
    assert bounds["cable.layer"] == Bound(0.0, 2.0, origin)
    for name in ("depth", "cut_depth", "plastic_depth", "conductor_damage", "residue", "stripped_length"):
        assert bounds[f"cable.{name}"] == Bound(0.0, math.inf, origin)
    # only outputs, and none of the motor or the gear train (their ranges depend on parameters)
    assert all(ref.startswith("cable.") for ref in bounds)


def test_a_scenario_bounds_table(tmp_path):
    text = SHORT + '\n[bounds]\n"gear.x" = { min = -1e-3, max = 0.011 }\ncable.f = { max = 500.0 }\n' \
                   'controller.u = { min = -12.5 }\n'
    path = write(tmp_path, text)
    bounds = cosim.load(path).bounds
    line = text.splitlines().index('"gear.x" = { min = -1e-3, max = 0.011 }') + 1
    assert bounds["gear.x"] == Bound(-1e-3, 0.011, f"set in {path} [bounds], line {line}")
    # a bound where the model declares one: the tighter of each side, each named by who set it
    assert bounds["cable.f"] == Bound(0.0, 500.0,
                                      f"declared by CablePlant.fmu; set in {path} [bounds], line {line + 1}")
    assert bounds["controller.u"] == Bound(-12.5, math.inf, f"set in {path} [bounds], line {line + 2}")
    # overrides: 'bounds.component.variable.side', over the file's
    bounds = cosim.load(path, {"bounds.cable.f.max": 400.0, "bounds.gear.v.max": 0.02}).bounds
    assert bounds["cable.f"] == Bound(0.0, 400.0, "declared by CablePlant.fmu; set by the override of bounds.cable.f")
    assert bounds["gear.v"] == Bound(-math.inf, 0.02, "set by the override of bounds.gear.v")
    assert bounds["gear.x"].origin.startswith("set in")  # untouched
    # a scenario given as a dict
    data = cosim.scenario.read(path).data
    assert cosim.load(data).bounds["gear.x"].origin == "set in the scenario's [bounds]"
    assert 0.005 in bounds["gear.x"] and 0.02 not in bounds["gear.x"] and math.nan not in bounds["cable.f"]


@pytest.mark.parametrize("table, key, expected", [
    ('"gear.xx" = { max = 1.0 }', 'bounds."gear.xx"', "did you mean 'x'"),
    ('"gaer.x" = { max = 1.0 }', 'bounds."gaer.x"', "did you mean 'gear'"),
    ('"gear.x" = { mx = 1.0 }', 'bounds."gear.x".mx', "did you mean 'max'"),
    ('"gear.x" = { min = 1.0, max = 1.0 }', 'bounds."gear.x"', "min (1) must be below max (1)"),
    ('"gear.x" = { min = nan }', 'bounds."gear.x".min', "finite"),
    ('"gear.x" = { max = inf }', 'bounds."gear.x".max', "finite"),
    ('"gear.x" = { max = "1" }', 'bounds."gear.x".max', "expected a number"),
    ('"gear.x" = { max = true }', 'bounds."gear.x".max', "expected a number"),
    ('"gear.x" = {}', 'bounds."gear.x"', "empty"),
    ('"gear.x" = 5.0', 'bounds."gear.x"', "expected a table"),
    ('"cable.cutting" = { max = 1 }', 'bounds."cable.cutting"', "is a Boolean: a bound is for a Real or integer"),
    ('"cable.gap" = { max = 1.0 }', 'bounds."cable.gap"', "is a parameter: its value is range-checked"),
    ('"cable.f" = { max = -1.0 }', 'bounds."cable.f"',
     "does not overlap the range [0, inf] (declared by CablePlant.fmu)"),
])
def test_bad_bounds_are_refused_with_key_and_line(tmp_path, table, key, expected):
    text = SHORT + f"\n[bounds]\n{table}\n"
    err = refusal(write(tmp_path, text))
    assert err.key == key and expected in str(err), str(err)
    assert err.line == len(text.splitlines())


def test_a_bad_bound_of_an_override_names_no_line(tmp_path):
    path = write(tmp_path, SHORT)
    err = refusal(path, {"bounds.cable.f.max": math.nan})
    assert (err.file, err.key, err.line) == (str(path), 'bounds."cable.f".max', None) and "finite" in str(err)
    err = refusal(path, {"bounds.cable.ff.max": 1.0})
    assert err.line is None and "did you mean 'f'" in str(err)


def test_a_bound_nobody_reads_is_warned(tmp_path):
    text = SHORT + '\n[bounds]\n"gear.nut_force" = { max = 2000.0 }\n'
    with pytest.warns(UserWarning, match="neither recorded nor a connected output"):
        structure = cosim.load(write(tmp_path, text))
    assert structure.bounds["gear.nut_force"].high == 2000.0
    assert not any("nut_force" in w for w in cosim.load(write(tmp_path, text), {
        "record.variables": ["gear.nut_force"]}).warnings)


def test_a_table_row_that_is_positive_declares_a_min_the_fmu_accepts(tmp_path):
    """The declared range is the range the FMU accepts: `positive` refuses 0, an FMI min is inclusive,
    so a positive Real must declare a min > 0; a positive Integer declares min = 1 by itself."""
    from conftest import write_table

    from cosim.fmu_build import BuildError
    from cosim.fmu_table import load_table
    from cosim.fmu_xml import generate_model_description

    row = {"name": "k", "causality": "parameter", "unit": "N/m", "start": 1.0, "positive": True, "description": "d"}
    with pytest.raises(BuildError, match="positive = true needs a min > 0"):
        load_table(write_table(tmp_path / "a", [row]))
    with pytest.raises(BuildError, match="positive = true needs a min > 0"):
        load_table(write_table(tmp_path / "b", [{**row, "min": 0.0}]))
    load_table(write_table(tmp_path / "c", [{**row, "min": 1e-9}]))
    count = {"name": "n", "causality": "parameter", "type": "Integer", "start": 2, "positive": True, "description": "d"}
    with pytest.raises(BuildError, match="a positive integer is at least 1"):
        load_table(write_table(tmp_path / "d", [{**count, "min": 0}]))
    xml = generate_model_description(load_table(write_table(tmp_path / "e", [count])), "{t}", [])
    assert 'min="1"' in xml
