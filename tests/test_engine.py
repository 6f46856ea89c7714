"""The engine apart from its application: a generic scenario of other FMUs gets generic metrics and
figures; the engine's modules name nothing of the wire stripper; a system structure is read,
checked and inspected without instantiating an FMU; plotting leaves matplotlib's backend alone; a
written run or sweep reads back."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim

ROOT = Path(__file__).resolve().parent.parent
OSCILLATOR = ROOT / "tests" / "models" / "oscillator.toml"
FULL_OPERATION = ROOT / "scenarios" / "full_operation.toml"
W0, ZETA, X0 = 10.0, 0.05, 0.1  # the oscillator's analytic constants (tests/models/README.md)

# what only the application may know: its plant, its physics, its controllers, its paper
APPLICATION_WORDS = r"motor|gear|cable|blade|insulat|conductor|(?<!\.)strip(?!\()|cutting|impedance|servo|screw|\bRLS\b|k_env|" \
                    r"ServoMotor|GearTrain|CablePlant|wire|Table 2|f_ref|controller|paper|" \
                    r"[\"']success[\"']|force_rmse|residue"


def engine_modules() -> list[Path]:
    """Every module of the engine: the package but its application (cosim/wirestripper/)."""
    package = ROOT / "cosim"
    return sorted(p for p in package.rglob("*.py") if "wirestripper" not in p.parts)


def test_the_engine_names_nothing_of_the_wire_stripper():
    found = []
    for path in engine_modules():
        for number, line in enumerate(path.read_text().splitlines(), 1):
            for match in re.finditer(APPLICATION_WORDS, line, flags=re.IGNORECASE):
                found.append(f"{path.relative_to(ROOT)}:{number}: {match.group(0)!r} in {line.strip()[:90]}")
    assert len(engine_modules()) > 20  # the check looks at the engine, not at nothing
    assert not found, "\n".join(found)


def analytic_x(t):
    wd = W0 * math.sqrt(1 - ZETA ** 2)
    return X0 * np.exp(-ZETA * W0 * t) * (np.cos(wd * t) + ZETA / math.sqrt(1 - ZETA ** 2) * np.sin(wd * t))


def test_a_generic_two_fmu_scenario_gets_generic_metrics_and_figures(test_fmus, tmp_path):
    out = tmp_path / "osc"
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(OSCILLATOR), "--plot", "-o", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metadata.json").read_text())["metrics"]
    frame = cosim.results.read_frame(out)
    t = frame.index.to_numpy()
    x = analytic_x(t)
    # the generic statistics of each output, against the analytic solution of the coupled plant
    assert metrics["mass.x:final"] == pytest.approx(x[-1], abs=5e-3 * X0)
    assert metrics["mass.x:max"] == pytest.approx(X0, rel=1e-9)  # the start: the largest excursion
    assert metrics["mass.x:min"] == pytest.approx(x.min(), abs=5e-3 * X0)
    assert metrics["mass.x:mean"] == pytest.approx(frame["mass.x"].mean(), rel=1e-12)
    assert metrics["spring.f:max"] == pytest.approx(frame["spring.f"].max(), rel=1e-12)
    assert not any(key.startswith(("force", "success", "residue")) for key in metrics)  # no stripping metrics
    # the first row shows the inputs every component starts from: its sources' values at t0
    for source, target in (("spring.f", "mass.f"), ("mass.x", "spring.x"), ("mass.v", "spring.v")):
        assert frame[target].iloc[0] == frame[source].iloc[0], target
    assert frame["spring.f"].iloc[0] == pytest.approx(-100.0 * X0)
    # one figure per component, drawn (not blank)
    from matplotlib.image import imread

    for name in ("mass.png", "spring.png"):
        image = imread(out / name)
        assert image.shape[0] > 200 and np.std(image[..., :3]) > 0.05, name
    assert f"wrote         {out / 'mass.png'}" in proc.stdout


def test_a_structure_is_read_and_checked_without_instantiating_anything(monkeypatch):
    from cosim import slaves
    from cosim.sweep import load_spec
    from cosim.wirestripper.study import comparison_specs

    def refuse(self, *args, **kwargs):
        raise AssertionError("an FMU was instantiated while only reading")

    monkeypatch.setattr(slaves.FMUSlave, "__init__", refuse)
    structure = cosim.load(FULL_OPERATION, {"simulation.stop": 9.0})
    assert structure.n_steps == 9000 and structure.settings.step == 1e-3
    assert [(ev.condition.text, ev.delay, ev.component, ev.variable) for ev in structure.events] == [
        ("controller.phase >= 2", 0.0, "cable", "rotation_speed"), ("controller.phase >= 2", 0.6, "cable", "rotation_speed"),
        ("controller.phase >= 2", 0.6, "cable", "stripping"), ("cable.strip_state >= 2", 0.0, "controller", "retract")]
    assert {"controller.phase", "cable.strip_state"} <= set(structure.recorded)  # what a condition reads is recorded
    variables = structure.variables().set_index(["component", "variable"])
    thickness = variables.loc[("cable", "insulation_thickness")]
    assert thickness.unit == "m" and thickness.start == 3.3e-3 and thickness.causality == "parameter"
    assert variables.loc[("reference", "value")].unit == "N"  # a profile takes its target's unit
    assert structure.components["gear"].model.path.name == "GearTrain.fmu"
    assert str(structure.connections[0]) == "controller.u -> motor.u"
    assert structure.analysis.signals["force"] == "cable.f"
    load_spec(ROOT / "scenarios" / "insulation_sweep.toml")
    trials, nominal = comparison_specs(FULL_OPERATION, n=5)
    assert len(load_spec(trials).runs()) == 5 * len(trials["variants"]) and load_spec(nominal).runs()


def test_plotting_leaves_the_matplotlib_backend_and_pyplot_alone(tmp_path):
    code = (
        "import sys, matplotlib\n"
        "matplotlib.use('svg')\n"
        "import cosim\n"
        f"r = cosim.run({str(ROOT / 'scenarios' / 'default.toml')!r}, {{'simulation.stop': 0.3}}, plot=True, "
        f"output={str(tmp_path / 'r')!r})\n"
        "figures = r.figures()\n"
        "assert len(figures) >= 4 and all(type(f).__name__ == 'Figure' for f in figures.values())\n"
        "print(matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["svg", "False"]
    assert {"force.png", "position.png", "voltage.png", "current.png"} <= {p.name for p in (tmp_path / "r").iterdir()}


def test_a_written_run_and_a_written_sweep_read_back(tmp_path):
    result = cosim.run(ROOT / "scenarios" / "default.toml", {"simulation.stop": 0.5}, output=tmp_path / "run")
    again = cosim.read(tmp_path / "run")
    assert isinstance(again, cosim.Result) and again.status == "ok"
    assert again.metrics == pytest.approx(result.metrics, nan_ok=True)
    assert again.frame.equals(result.frame) and again.units == result.units
    assert again.figures()  # a result read back still draws its signals
    spec = {"scenario": str(ROOT / "scenarios" / "default.toml"), "design": {"kind": "list"},
            "parameters": {"cable.insulation_thickness": {"values": [3.0e-3, 3.2e-3]}},
            "overrides": {"simulation.stop": 0.2}}
    swept = cosim.sweep(cosim.load_spec(spec), "serial", folder=tmp_path / "sweep", progress=False)
    back = cosim.read(tmp_path / "sweep")
    assert isinstance(back, cosim.SweepResult) and back.summary.equals(swept.summary)
    with pytest.raises(FileNotFoundError):
        cosim.read(tmp_path)
