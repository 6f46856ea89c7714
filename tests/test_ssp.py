"""SSP archives: a scenario of the project's FMUs exported as an .ssp validates against the SSP 1.0
schemas, reads back into the same system structure, and runs to the same outputs in cosim, in OSP's
libcosim (libcosimpy) and in Ecos (ecospy); bad archives and inexpressible scenarios get clear errors.

Why the open-loop plant is ServoMotor + GearTrain with the voltage and the load force as constant
start values: every engine here steps FMUs by fixed-step Jacobi, but they differ in what they do at a
communication point. cosim evaluates direct feed-through in dependency order (the new input set, the
output read again), Ecos sets the transferred inputs and reads every output once more in one pass
(any order), libcosim reads the outputs right after the step and re-evaluates nothing. With the motor
(no feed-through) driving the gear (x feeds through from tau and f), one pass is the dependency order,
so Ecos and cosim coincide on every output, and libcosim on every output but the gear's x, whose
value libcosim reports with the torque of the step before. CablePlant would add a second level of
feed-through (gear.x -> cable.f) and, fed back to the gear, an algebraic loop that cosim iterates and
the others exchange with a step's delay: not the same algorithm, so it is left out of the comparison.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.blocks import PythonBlock, input_, output, register_block
from cosim.checks import ScenarioError
from cosim.ssp import SSD_FILE, export_ssp, read_ssp

PLANT = """
title = "Open-loop plant: a constant voltage drives the gear train against a constant load"
connections = ["motor.tau -> gear.tau", "gear.w -> motor.w"]

[simulation]
stop = 0.3
step = 1e-3
algorithm = "jacobi"   # the algorithm libcosim and Ecos have
extrapolation = 0      # neither extrapolates

[components.motor]
fmu = "ServoMotor"
parameters = { u = 6.0, R = 2.0 }   # the voltage as an unconnected input's start value, not a block

[components.gear]
fmu = "GearTrain"
parameters = { f = 3.0, F_coulomb = 0.8 }
"""
OUTPUTS = ["motor.tau", "motor.i", "gear.w", "gear.phi", "gear.x", "gear.v", "gear.x_encoder"]
FEEDTHROUGH = "gear.x"  # depends directly on gear.tau (and gear.f)
N_STEPS = 300


@register_block("test_ssp_gain")
class Gain(PythonBlock):
    """A block: what SSP cannot describe."""

    VARIABLES = [input_("a", "V"), output("b", "V")]
    FEEDTHROUGH = {"b": ("a",)}

    def compute(self, time):
        self.values[self.i_b] = 2.0 * self.values[self.i_a]


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    """The plant scenario, its archive and the folder they are in (the archive's FMUs cached there)."""
    folder = tmp_path_factory.mktemp("ssp")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("COSIM_SSP_CACHE", str(folder / "cache"))
        scenario = folder / "plant.toml"
        scenario.write_text(PLANT)
        archive = export_ssp(cosim.load(scenario), folder / "plant.ssp")
        yield scenario, archive, folder


@pytest.fixture(autouse=True)
def ssp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_SSP_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def cosim_outputs(plant):
    """cosim's outputs of the archive at t_1 ... t_N (the engines' first recorded point is after a step)."""
    _, archive, folder = plant
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("COSIM_SSP_CACHE", str(folder / "cache"))
        frame = cosim.run(archive, write_files=False).frame
    assert len(frame) == N_STEPS + 1
    return frame[OUTPUTS].to_numpy()[1:]


def relative_error(values: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Per output: the largest deviation over the run relative to the output's scale (its peak)."""
    scale = np.maximum(np.max(np.abs(reference), axis=0), 1e-300)
    return dict(zip(OUTPUTS, np.max(np.abs(values - reference), axis=0) / scale))


# ---- the archive ---------------------------------------------------------------------------------


def test_export_holds_the_fmus_and_validates_against_the_ssp_schemas(plant):
    from lxml import etree
    import fmpy.ssp

    _, archive, _ = plant
    schemas = Path(fmpy.ssp.__file__).parent / "schema"
    with zipfile.ZipFile(archive) as z:
        assert sorted(z.namelist()) == sorted([SSD_FILE, "resources/ServoMotor.fmu", "resources/GearTrain.fmu",
                                               "resources/motor.ssv", "resources/gear.ssv"])
        ssd = etree.fromstring(z.read(SSD_FILE))
        ssd_schema = etree.XMLSchema(file=str(schemas / "SystemStructureDescription.xsd"))
        assert ssd_schema.validate(ssd), ssd_schema.error_log
        ssv_schema = etree.XMLSchema(file=str(schemas / "SystemStructureParameterValues.xsd"))
        for name in ("resources/motor.ssv", "resources/gear.ssv"):
            assert ssv_schema.validate(etree.fromstring(z.read(name))), ssv_schema.error_log
        structure = cosim.load(plant[0])
        for comp, member in (("motor", "resources/ServoMotor.fmu"), ("gear", "resources/GearTrain.fmu")):
            assert z.read(member) == structure.components[comp].model.path.read_bytes()
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    units = {c.get("name"): c.find("ssc:Real", ns).get("unit") for c in ssd.iterfind(".//ssd:Connector", ns)}
    assert units["u"] == "V" and units["tau"] == "N.m"
    assert {u.get("name") for u in ssd.iterfind("ssd:Units/ssc:Unit", ns)} >= {"V", "N.m", "rad/s", "A", "m"}


def test_round_trip_keeps_components_connections_start_values_and_settings(tmp_path):
    """Through an archive and back: the same FMUs (bytes), connections, typed start values (Real,
    Integer, Boolean) and settings, including Gauss-Seidel's given order and a multi-rate component."""
    scenario = tmp_path / "closed.toml"
    scenario.write_text("""
title = "The whole plant, closed through the contact"
connections = ["motor.tau -> gear.tau", "gear.w -> motor.w", "gear.x -> cable.x", "gear.v -> cable.v",
               "cable.f -> gear.f"]
[simulation]
start = 0.5
stop = 0.75
step = 5e-4
algorithm = "gauss-seidel"
extrapolation = 1
order = ["gear", "cable", "motor"]
[components.motor]
fmu = "ServoMotor"
parameters = { u = 2.5 }
step_multiple = 2
[components.gear]
fmu = "GearTrain"
parameters = { encoder_counts = 1024 }
[components.cable]
fmu = "CablePlant"
parameters = { insulation_thickness = 3.1e-3, seed = 7, cutting = false, stiffness_scale = 0.1 }
""")
    original = cosim.load(scenario)
    archive = export_ssp(original, tmp_path / "closed.ssp")
    data = read_ssp(archive)
    assert data["simulation"] == {"start": 0.5, "stop": 0.75, "step": 5e-4, "algorithm": "gauss-seidel",
                                  "extrapolation": 1, "order": ["gear", "cable", "motor"], "feedthrough": "evaluate"}
    back = cosim.load(archive)

    def digest(comp):
        return hashlib.sha256(comp.model.path.read_bytes()).hexdigest()

    assert list(back.components) == list(original.components)
    for name, comp in original.components.items():
        again = back.components[name]
        assert again.model.name == comp.model.name and digest(again) == digest(comp)
        assert again.start_values == comp.start_values
        assert [type(v) for v in again.start_values.values()] == [type(v) for v in comp.start_values.values()]
        assert again.step_multiple == comp.step_multiple
    assert back.components["cable"].start_values["cutting"] is False
    assert back.components["cable"].start_values["seed"] == 7
    assert [str(c) for c in back.connections] == [str(c) for c in original.connections]
    assert back.settings.step == original.settings.step and back.n_steps == original.n_steps == 500
    for key in ("start", "stop", "algorithm", "extrapolation", "feedthrough", "step_multiples"):
        assert getattr(back.settings, key) == getattr(original.settings, key), key
    assert back.order == original.order and back.title == original.title


def test_the_archive_runs_in_cosim_as_the_scenario_does(plant, cosim_outputs):
    scenario, archive, _ = plant
    direct = cosim.run(scenario, write_files=False).frame
    assert np.array_equal(direct[OUTPUTS].to_numpy()[1:], cosim_outputs)
    assert np.all(direct["motor.u"] == 6.0) and np.all(direct["gear.f"] == 3.0)
    assert np.max(np.abs(cosim_outputs[:, OUTPUTS.index("gear.w")])) > 100.0  # the plant moved


# ---- other engines run the same archive -----------------------------------------------------------


def test_libcosim_runs_the_archive_to_cosims_outputs(plant, cosim_outputs):
    """libcosim loads the archive itself (its step from the OSP annotation, the start values from
    the parameter sets). It reads outputs right after a step and re-evaluates no direct feed-through:
    cosim with `feedthrough = "delayed"` is that algorithm, and every output agrees within 1e-9 of its
    scale; cosim's default (feed-through evaluated after the new inputs) differs in the gear's x only,
    which libcosim reports with the torque of the step before."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    _, archive, _ = plant
    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(str(archive))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {name: execution.slave_index_from_instance_name(name) for name in ("motor", "gear")}
    refs = {name: {(v.name.decode() if isinstance(v.name, bytes) else v.name): v.reference
                   for v in execution.slave_variables(i)} for name, i in index.items()}

    def value(ref):
        name, var = ref.split(".")
        return observer.last_real_values(index[name], [refs[name][var]])[0]

    rows = []
    for _ in range(N_STEPS):
        assert execution.step()
        rows.append([value(ref) for ref in OUTPUTS])
    assert value("motor.u") == 6.0 and value("gear.f") == 3.0 and value("motor.R") == 2.0
    errors = relative_error(np.array(rows), cosim_outputs)
    assert all(error <= 1e-9 for ref, error in errors.items() if ref != FEEDTHROUGH), errors
    assert errors[FEEDTHROUGH] > 1e-9, errors  # the documented difference of the algorithms, not noise
    _, _, folder = plant
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("COSIM_SSP_CACHE", str(folder / "cache"))
        delayed = cosim.run(archive, {"simulation.feedthrough": "delayed"}, write_files=False).frame
    errors = relative_error(np.array(rows), delayed[OUTPUTS].to_numpy()[1:])
    assert all(error <= 1e-9 for error in errors.values()), errors


def test_ecos_runs_the_archive_to_cosims_outputs(plant, cosim_outputs, tmp_path):
    """Ecos loads the archive, applies its parameter sets by their name (the scenario's) and matches
    every output, the feed-through one included, within 1e-9 of its scale (bit for bit when measured)."""
    from ecospy import EcosSimulation

    _, archive, _ = plant
    unpacked = tmp_path / "unpacked"  # Ecos takes an SSP's folder too; from an .ssp it leaves its unzipped copy behind
    with zipfile.ZipFile(archive) as z:
        z.extractall(unpacked)
    simulation = EcosSimulation(1e-3, ssp_path=str(unpacked))
    try:
        assert simulation.init(0.0, "plant")
        rows = []
        for _ in range(N_STEPS):
            simulation.step()
            rows.append([simulation.get_real(ref.replace(".", "::")) for ref in OUTPUTS])
        assert simulation.get_real("motor::u") == 6.0 and simulation.get_real("gear::f") == 3.0
        simulation.terminate()
    finally:
        simulation.free()
    errors = relative_error(np.array(rows), cosim_outputs)
    assert all(error <= 1e-9 for error in errors.values()), errors


# ---- a scenario that references an archive ------------------------------------------------------


def test_a_scenario_adds_to_and_overrides_the_archive(plant, tmp_path):
    """ssp = "plant.ssp": its own [simulation], parameters, a profile into an input the archive gave a
    start value and [record] add to or override the archive's."""
    _, archive, _ = plant
    scenario = tmp_path / "driven.toml"
    scenario.write_text(f"""
ssp = "{archive}"
[simulation]
stop = 0.1
[components.gear.parameters]
f = 5.0
[reference]
target = "motor.u"
kind = "constant"
value = 6.0
[record]
variables = ["motor.*", "gear.*"]
""")
    structure = cosim.load(scenario)
    assert list(structure.components) == ["motor", "gear", "reference"]
    assert structure.components["gear"].start_values == {"f": 5.0, "F_coulomb": 0.8}
    assert structure.components["motor"].start_values == {"R": 2.0}  # u is connected now
    assert structure.settings.stop == 0.1 and structure.settings.algorithm == "jacobi"
    assert "reference.value -> motor.u" in [str(c) for c in structure.connections]
    driven = cosim.run(structure, write_files=False).frame
    alone = cosim.run(archive, {"gear.f": 5.0, "simulation.stop": 0.1}, write_files=False).frame
    assert np.array_equal(driven[OUTPUTS].to_numpy(), alone[OUTPUTS].to_numpy())


# ---- errors -----------------------------------------------------------------------------------------


def test_export_refuses_blocks_and_events(plant, tmp_path):
    scenario = tmp_path / "with_block.toml"
    scenario.write_text(PLANT.replace('connections = [', 'connections = ["gain.b -> motor.u", ')
                        .replace("u = 6.0, ", "") + """
[components.gain]
block = "test_ssp_gain"
parameters = { a = 3.0 }

[[events]]
time = 0.1
set = "gear.f"
value = 4.0
""")
    with pytest.raises(ScenarioError) as info:
        export_ssp(cosim.load(scenario), tmp_path / "x.ssp")
    message = str(info.value)
    assert info.value.key == "components.gain" and "gain (block 'test_ssp_gain')" in message
    assert "events" in message and "cannot be expressed in SSP" in message
    assert not (tmp_path / "x.ssp").exists()
    profile = tmp_path / "with_profile.toml"  # the command line: a [reference] profile is a block too
    profile.write_text(PLANT.replace("u = 6.0, ", "") + '[reference]\ntarget = "motor.u"\nkind = "constant"\n'
                       'value = 6.0\n')
    env = {**os.environ, "COSIM_SSP_CACHE": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "export-ssp", str(profile), "-o",
                           str(tmp_path / "x.ssp")], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert f"{profile}:" in proc.stderr and "reference (the [reference] profile)" in proc.stderr
    assert not (tmp_path / "x.ssp").exists()


def rewritten(archive: Path, target: Path, edit) -> Path:
    """A copy of the archive with its SSD text passed through `edit`."""
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == SSD_FILE:
                data = edit(data.decode()).encode()
            dst.writestr(item, data)
    return target


NESTED = '<ssd:System name="inner"><ssd:Elements/></ssd:System></ssd:Elements>'
DICTIONARY = '</ssd:Connections><ssd:SignalDictionaries><ssd:SignalDictionary name="bus"/></ssd:SignalDictionaries>'


@pytest.mark.parametrize("edit, where, expected", [
    (lambda t: t.replace('startElement="motor" startConnector="tau"', 'startElement="moter" startConnector="tau"'),
     "ssd:Connection[0] (moter.tau -> gear.tau)", "startElement 'moter' is not a component of the system (did "
     "you mean 'motor'?)"),
    (lambda t: t.replace('endConnector="w"', 'endConnector="omega"'), "ssd:Connection[1]",
     "endConnector 'omega' is not a connector of component 'motor'"),
    (lambda t: t.replace("</ssd:Elements>", NESTED, 1), "ssd:Elements/ssd:System 'inner'",
     "nested systems are not supported"),
    (lambda t: t.replace("</ssd:Connections>", DICTIONARY), "ssd:SignalDictionaries",
     "signal dictionaries are not supported"),
    (lambda t: t.replace('endConnector="tau"/>', 'endConnector="tau"><ssc:LinearTransformation factor="2"/>'
                                                 '</ssd:Connection>'),
     "ssd:Connection[0]", "LinearTransformation on a connection is not supported"),
    (lambda t: t.replace('source="resources/GearTrain.fmu"', 'source="resources/Gear.fmu"'),
     "ssd:Component 'gear'", "source 'resources/Gear.fmu' is not a file of the archive"),
    (lambda t: t.replace("<ssd:System ", "<ssd:Sys "), "SystemStructure.ssd", "not valid XML"),
])
def test_bad_archives_name_the_file_and_the_element(plant, tmp_path, edit, where, expected):
    _, archive, _ = plant
    bad = rewritten(archive, tmp_path / "bad.ssp", edit)
    with pytest.raises(ScenarioError) as info:
        cosim.load(bad)
    assert str(info.value).startswith(f"{bad}: ") and where in info.value.key, str(info.value)
    assert expected in str(info.value)


def test_a_file_that_is_not_an_archive(tmp_path):
    not_zip = tmp_path / "notes.ssp"
    not_zip.write_text("not a zip")
    with pytest.raises(ScenarioError, match="not an SSP archive: not a zip file"):
        read_ssp(not_zip)
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("resources/readme.txt", "nothing")
    with pytest.raises(ScenarioError, match=f"no {SSD_FILE} at its root"):
        cosim.load(empty)
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(empty)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path, env={**os.environ, "COSIM_SSP_CACHE": str(tmp_path / "c")})
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and SSD_FILE in proc.stderr


def test_a_referenced_archive_that_is_missing_names_the_key_and_line(tmp_path):
    scenario = tmp_path / "ref.toml"
    scenario.write_text('title = "x"\nssp = "nowhere.ssp"\n[simulation]\nstop = 1.0\nstep = 1e-3\n')
    with pytest.raises(ScenarioError) as info:
        cosim.load(scenario)
    assert info.value.key == "ssp" and info.value.line == 2 and "does not exist" in str(info.value)


def test_the_archive_cache_is_reused_and_keyed_by_content(plant, tmp_path):
    _, archive, _ = plant
    first = Path(read_ssp(archive)["components"]["motor"]["fmu"])
    stamp = first.stat().st_mtime_ns
    assert Path(read_ssp(archive)["components"]["motor"]["fmu"]).stat().st_mtime_ns == stamp  # not extracted again
    changed = rewritten(archive, tmp_path / "changed.ssp", lambda t: t.replace('name="plant"', 'name="other"', 1))
    other = Path(read_ssp(changed)["components"]["motor"]["fmu"])
    assert other.parent.parent != first.parent.parent and other.read_bytes() == first.read_bytes()
    assert str(first).startswith(str(tmp_path / "cache"))
    assert sorted(p.name for p in first.parent.iterdir()) == ["GearTrain.fmu", "ServoMotor.fmu"]  # FMUs only
