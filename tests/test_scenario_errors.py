"""Bad scenarios get clear errors: file, key path, line and what was expected; exit code 2 and no
traceback from the command line; an unconnected input is a warning."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

import cosim
from cosim.blocks import PythonBlock, input_, output, register_block
from cosim.checks import ScenarioError

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = (ROOT / "scenarios" / "default.toml").read_text()


@register_block("test_force_to_position")
class ForceToPosition(PythonBlock):
    """A block with direct feed-through from a force to a position, to close an algebraic loop."""

    VARIABLES = [input_("f", "N"), output("x", "m")]
    FEEDTHROUGH = {"x": ("f",)}

    def compute(self, time):
        self.values[self.i_x] = 1e-6 * self.values[self.i_f]


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def error_of(path: Path) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        cosim.run(path, write_files=False)
    return info.value


def test_unknown_top_level_key_suggests_nearest(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace("[simulation]", "[simulaton]")))
    assert err.key == "simulaton" and "did you mean 'simulation'" in str(err)
    assert err.line == DEFAULT.replace("[simulation]", "[simulaton]").splitlines().index("[simulaton]") + 1
    assert str(err).startswith(f"{tmp_path / 'bad.toml'}:{err.line}: ")


def test_misspelled_parameter_names_component_and_line(tmp_path):
    text = DEFAULT.replace("insulation_thickness = 3.3e-3", "insulation_thicknes = 3.3e-3")
    err = error_of(write(tmp_path, text))
    assert err.key == "components.cable.parameters.insulation_thicknes"
    assert "did you mean 'insulation_thickness'" in str(err)
    assert err.line == next(k + 1 for k, line in enumerate(text.splitlines()) if "insulation_thicknes " in line)


def test_misspelled_component_key(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace('parameters = { feed_speed', 'paramters = { feed_speed')))
    assert err.key == "components.controller.paramters" and "did you mean 'parameters'" in str(err)


def test_unknown_component_and_variable_in_connection(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace('"gear.x -> cable.x"', '"gaer.x -> cable.x"')))
    assert err.key.startswith("connections[") and "unknown component 'gaer'" in str(err)
    assert "did you mean 'gear'" in str(err)
    text = DEFAULT.replace('"gear.v -> cable.v"', '"gear.speed -> cable.v"')
    err = error_of(write(tmp_path, text))
    assert "GearTrain" not in str(err) and "gear has no variable 'speed'" in str(err)
    assert err.line == next(k + 1 for k, line in enumerate(text.splitlines()) if "gear.speed" in line)


def test_unit_and_type_mismatch(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace('"gear.x -> cable.x"', '"gear.w -> cable.x"')))
    assert "unit mismatch" in str(err) and "[rad/s]" in str(err) and "[m]" in str(err)
    err = error_of(write(tmp_path, DEFAULT.replace('"gear.x_encoder -> controller.x"', '"cable.layer -> controller.x"')))
    assert "type mismatch" in str(err) and "Integer" in str(err)


def test_input_driven_twice(tmp_path):
    text = DEFAULT.replace('"gear.x -> cable.x",', '"gear.x -> cable.x",\n    "cable.cut_depth -> controller.x",')
    err = error_of(write(tmp_path, text))
    assert "input controller.x is driven twice: by cable.cut_depth and by gear.x_encoder" in str(err)
    assert err.line == next(k + 1 for k, line in enumerate(text.splitlines()) if '"gear.x_encoder -> controller.x"' in line)


def test_unconnected_input_is_a_warning(tmp_path):
    text = DEFAULT.replace('    "cable.f -> controller.f",\n', "").replace("stop = 2.0", "stop = 0.01")
    result = cosim.run(write(tmp_path, text), write_files=False)
    assert any("controller.f is not connected" in w for w in result.warnings)


def test_algebraic_loop_is_reported_with_its_cycle(tmp_path):
    text = DEFAULT.replace('"gear.x -> cable.x",', '"loop.x -> cable.x",\n    "cable.f -> loop.f",')
    text += '\n[components.loop]\nblock = "test_force_to_position"\n'
    err = error_of(write(tmp_path, text))
    # a loop of FMUs is solved; one through a Python block cannot be iterated, and says so
    assert "algebraic loop" in str(err) and "Python block loop" in str(err) and "cannot be iterated" in str(err)
    cycle = str(err).split("feed-through: ")[1].split(" (")[0].split(" -> ")
    assert cycle[0] == cycle[-1] and sorted(cycle[:-1]) == ["cable.f", "cable.x", "loop.f", "loop.x"]
    start = cycle.index("cable.x")  # the order along the loop, whatever node it starts from
    assert (cycle[:-1] * 2)[start:start + 4] == ["cable.x", "cable.f", "loop.f", "loop.x"]


def test_value_out_of_declared_range(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace("cutting = true", "cutting = true, stiffness_scale = -2.0")))
    assert err.key == "components.cable.parameters.stiffness_scale" and "outside the declared range" in str(err)
    err = error_of(write(tmp_path, DEFAULT.replace("cutting = true", "cutting = 1")))
    assert "Boolean" in str(err)


def test_missing_and_broken_fmu(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace('fmu = "CablePlant"', 'fmu = "models/Cable.fmu"')))
    assert err.key == "components.cable.fmu" and str(tmp_path / "models" / "Cable.fmu") in str(err)
    (tmp_path / "Broken.fmu").write_bytes(b"this is not a zip file")
    err = error_of(write(tmp_path, DEFAULT.replace('fmu = "CablePlant"', 'fmu = "Broken.fmu"')))
    assert "cannot load FMU" in str(err) and "Broken.fmu" in str(err)
    err = error_of(write(tmp_path, DEFAULT.replace('fmu = "CablePlant"', 'fmu = "CabelPlant"')))
    assert "did you mean 'CablePlant'" in str(err)


def test_event_checks(tmp_path):
    base = DEFAULT.replace("stop = 2.0", "stop = 0.1")
    err = error_of(write(tmp_path, base + '\n[[events]]\ntime = 0.0505\nset = "cable.stiffness_scale"\nvalue = 2.0\n'))
    assert "not on a macro-step boundary" in str(err)
    err = error_of(write(tmp_path, base + '\n[[events]]\ntime = 0.05\nset = "cable.insulation_thickness"\nvalue = 2e-3\n'))
    assert "not a tunable parameter" in str(err)
    err = error_of(write(tmp_path, base + '\n[[events]]\ntime = 0.05\nset = "cable.x"\nvalue = 2e-3\n'))
    assert "connected from gear.x" in str(err)


def test_a_condition_in_numpy_arithmetic_neither_crashes_nor_fires_on_nan(tmp_path):
    """1/time at t = 0 is inf (no ZeroDivisionError), and a comparison with a value that is nan (the
    supervisor's estimates before it runs) is false."""
    base = DEFAULT.replace("stop = 2.0", "stop = 0.01")
    events = ('\n[[events]]\nwhen = "1 / time > 2"\nset = "cable.stiffness_scale"\nvalue = 2.0\n'
              '\n[[events]]\nwhen = "cable.f / 0 < 0"\nset = "cable.stiffness_scale"\nvalue = 3.0\n')
    result = cosim.run(write(tmp_path, base + events), write_files=False)
    assert [e["set"] for e in result.fired_events] == ["cable.stiffness_scale"]  # 0/0 is nan: no event
    assert result.fired_events[0]["held_s"] == 0.0


@pytest.mark.parametrize("table, key, expected", [
    ('when = "cable.f > 1"\ntime = 0.05', "events[0]", "either 'time'"),
    ('value_missing = 1', "events[0].value_missing", "unknown key"),
    ('when = "cable.residu > 1"', "events[0].when", "cable has no variable 'residu' (did you mean 'residue'?)"),
    ('when = "cabel.f > 1"', "events[0].when", "unknown component 'cabel'"),
    ('when = "f > 1"', "events[0].when", "unknown name 'f'"),
    ('when = "cable.f >"', "events[0].when", "not an expression"),
    ('when = "__import__(\'os\').system(\'true\') > 0"', "events[0].when", "the only functions are abs, min and max"),
    ('when = "cable.f[0] > 1"', "events[0].when", "is not allowed in a condition"),
    ('when = 3', "events[0].when", "expected an expression"),
    ('when = "max(cable.f) > 1"', "events[0].when", "max takes two or more arguments"),
    ('when = "abs(cable.f, 1) > 1"', "events[0].when", "abs takes one argument"),
    ('when = "cable.f"', "events[0].when", "is a value, not a condition"),
    ('when = "' + "-" * 80 + 'cable.f > 1"', "events[0].when", "nested"),
    ('when = "cable.f > 1"\ndelay = -1.0', "events[0].delay", "expected a number >= 0.0"),
    ('time = 0.05\ndelay = 1.0', "events[0].delay", "belongs to a condition event"),
])
def test_condition_event_checks(tmp_path, table, key, expected):
    base = DEFAULT.replace("stop = 2.0", "stop = 0.1")
    body = table if "value_missing" in table else table + '\nset = "cable.stiffness_scale"\nvalue = 2.0'
    if "value_missing" in table:
        body = 'when = "cable.f > 1"\nset = "cable.stiffness_scale"\nvalue = 2.0\n' + table
    err = error_of(write(tmp_path, base + f"\n[[events]]\n{body}\n"))
    assert err.key == key and expected in str(err), str(err)


def test_cli_exit_code_2_and_no_traceback(tmp_path):
    path = write(tmp_path, DEFAULT.replace("algorithm = \"gauss-seidel\"", "algorithm = \"gauss-siedel\""))
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "simulation.algorithm" in proc.stderr and "did you mean 'gauss-seidel'" in proc.stderr
    assert not (tmp_path / "results").exists()  # nothing written for a scenario that never ran


def test_invalid_toml_names_the_line(tmp_path):
    err = error_of(write(tmp_path, DEFAULT.replace("stop = 2.0", "stop = = 2.0")))
    assert "not valid TOML" in str(err) and err.line is not None


def test_reference_profile_errors(tmp_path):
    base = DEFAULT.replace('block = "position_feed"', 'block = "pid_force"').replace(
        "parameters = { feed_speed = 2e-3, target_position = 2.6e-3 }", "")
    err = error_of(write(tmp_path, base + '\n[reference]\ntarget = "controller.f_ref"\nkind = "step"\n'
                                           'initial = 0.0\nfinal = 40.0\ntime = 0.5\ntme = 1\n'))
    assert err.key == "reference.tme" and "did you mean 'time'" in str(err)
    assert err.line == len(base.splitlines()) + 8  # the last line written
    err = error_of(write(tmp_path, base + '\n[reference]\ntarget = "controller.f_ref"\nkind = "constant"\n'
                                           'value = nan\n'))
    assert err.key == "reference.value" and "finite" in str(err)
    err = error_of(write(tmp_path, base + '\n[reference]\ntarget = "controller.f_reff"\nkind = "constant"\n'
                                           'value = 1.0\n'))
    assert err.key == "reference.target" and "did you mean 'f_ref'" in str(err)


def test_an_analysis_signal_that_is_not_recorded_is_a_warning(tmp_path):
    result = cosim.run(write(tmp_path, DEFAULT.replace("stop = 2.0", "stop = 0.1")),
                       {"record.variables": ["gear.*"]}, write_files=False)
    warning = next(w for w in result.warnings if "not recorded" in w)
    assert "force (cable.f)" in warning and "voltage (motor.u)" in warning
    assert "peak_force_N" not in result.metrics and "max_blade_position_m" in result.metrics


@pytest.mark.parametrize("override, key, expected", [
    ({"analysis.kind": ["generic"]}, "analysis.kind", "unknown analysis"),
    ({"components.controller.block": {"name": "x"}}, "components.controller.block", "unknown block"),
    ({"components.controller": "pid_force"}, "components.controller", "expected 'components.controller.KEY'"),
    ({"components.contoller.block": "pid_force"}, "components.contoller.block", "did you mean 'controller'"),
])
def test_malformed_overrides_are_clear_errors(tmp_path, override, key, expected):
    with pytest.raises(ScenarioError) as info:
        cosim.run(write(tmp_path, DEFAULT), override, write_files=False)
    assert info.value.key == key and expected in str(info.value)
