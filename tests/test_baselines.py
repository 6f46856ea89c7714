"""The baseline force controllers of the paper's Table 2 (cosim.wirestripper.baselines) on the paper's scenarios:
no numerical failure, force tracking before and after the tenfold stiffness jump, online adaptation,
seeded sensor noise."""

import re
from pathlib import Path

import numpy as np
import pytest

import cosim
from conftest import hand_set, on_linear_spring
import cosim.wirestripper  # noqa: F401  (registers the baseline blocks)
from cosim.blocks import BLOCKS

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
BASELINES = ["pid_force", "fuzzy_pid", "rbf_adaptive", "bspline_wavelet_adaptive", "log_sliding_mode"]
SCENARIO_NAMES = ["constant_force_stiffness_jump", "sine_force_stiffness_jump", "ramp_force_stiffness_jump",
                  "full_operation"]
# what each baseline adapts online, recorded as a local: (column, value before adaptation)
ADAPTED = {
    "pid_force": ("integral_voltage", None),  # fixed gains; the integral is the learned bias
    "fuzzy_pid": ("kp_adapted", "kp"),
    "rbf_adaptive": ("weight_norm", 0.0),
    "bspline_wavelet_adaptive": ("weight_norm", 0.0),
    "log_sliding_mode": ("switching_gain", "gain_initial"),
}
TOLERANCE_N = 2.0  # mean abs(f − f_r) in the windows before and after the jump


def scenario_text(scenario: str, block: str) -> str:
    text = (SCENARIOS / f"{scenario}.toml").read_text()
    assert 'block = "rls_impedance"' in text
    text = text.replace('block = "rls_impedance"', f'block = "{block}"')
    return text  # the scenarios' controller parameters (the depth stop, detect_conductor) are common to all


_CACHE = {}


def result(scenario: str, block: str):
    key = (scenario, block)
    if key not in _CACHE:
        _CACHE[key] = cosim.run(scenario_text(scenario, block), write_files=False)
    return _CACHE[key]


def window_error(frame, start, stop, reference=20.0):
    t = frame.index.to_numpy()
    m = (t >= start) & (t < stop)
    return float(np.mean(np.abs(frame["cable.f"].to_numpy()[m] - reference)))


@pytest.fixture(scope="module", autouse=True)
def built(plant_fmus):
    return plant_fmus


UNIT_SYMBOLS = {"1", "N", "m", "s", "V", "A", "kg", "rad"}


def test_registered_with_documented_parameters():
    """Every parameter of every baseline says what it is and has a unit written in known symbols."""
    for name in BASELINES:
        block = BLOCKS[name]("controller")
        own = [spec for spec in block.variables.values() if spec.causality == "parameter"]
        assert len(own) > 10, name
        for spec in own:
            assert len(spec.description.split()) >= 3, (name, spec.name)
            symbols = set(re.split(r"[./()]", spec.unit)) - {""}
            assert symbols <= UNIT_SYMBOLS, (name, spec.name, spec.unit)


@pytest.mark.parametrize("block", BASELINES)
@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_runs_without_failure(scenario, block):
    res = result(scenario, block)  # raises RunFailed on a numerical failure
    frame = res.frame
    stop = 13.0 if scenario == "full_operation" else 4.0
    assert frame.index[-1] == pytest.approx(stop)
    # nan until first contact (ForceController), and the supervisor's estimates while it does not run
    by_design_nan = ["controller.surface_at_contact", "controller.residue_estimate",
                     "controller.groove_depth_estimate", "controller.cut_force_estimate"]
    values = frame.drop(columns=by_design_nan)
    assert np.all(np.isfinite(values.to_numpy())), [c for c in values if not np.all(np.isfinite(values[c]))]
    assert np.isfinite(frame["controller.surface_at_contact"].iloc[-1])
    u = frame["controller.u"].to_numpy()
    assert np.max(np.abs(u)) <= 12.0 + 1e-12
    assert np.max(frame["cable.f"].to_numpy()) < 1e3  # no numerical blow-up


@pytest.mark.parametrize("block", BASELINES)
def test_constant_force_tracking_before_and_after_the_jump(block):
    """On the environment the laws assume (a linear spring; the cable's contact is elastic-plastic)."""
    # with the hand-set gains, designed on this spring (the equal tuning's are the physical cable's)
    frame = cosim.run(on_linear_spring(scenario_text("constant_force_stiffness_jump", block)), hand_set(block),
                      write_files=False).frame
    assert window_error(frame, 1.5, 2.0) < TOLERANCE_N
    assert window_error(frame, 3.5, 4.0) < TOLERANCE_N
    # settled, not a limit cycle: the voltage is steady at the end
    t = frame.index.to_numpy()
    assert np.std(frame["controller.u"].to_numpy()[t >= 3.5]) < 0.05


@pytest.mark.parametrize("block", BASELINES)
def test_full_operation_cuts_through_and_retracts(block):
    """The depth stop holds the feed, the ring is cut through all around, the pull strips, the blade
    returns; the strands are dented only by a feed that overshoots the stop onto the crown under the blade
    (measured with the equal-tuning gains: 0-22.6 um, tests/test_controllers.py)."""
    frame = result("full_operation", block).frame
    last = frame.iloc[-1]
    assert last["controller.phase"] == 3.0  # retracted
    assert (frame["controller.phase"] == 2.0).any()  # the depth stop held the feed
    assert last["cable.residue_max"] < 50e-6 and last["cable.cut_through_fraction"] == 1.0  # through all around
    assert last["cable.conductor_damage"] <= 30e-6
    assert last["cable.strip_state"] == 2 and last["cable.stripped_length"] == pytest.approx(0.1, abs=1e-5)
    assert abs(last["gear.x"]) < 1e-4  # back at the start


@pytest.mark.parametrize("block", BASELINES)
def test_adaptation_adapts(block):
    frame = result("constant_force_stiffness_jump", block).frame
    column, initial = ADAPTED[block]
    values = frame[f"controller.{column}"].to_numpy()
    if isinstance(initial, str):
        initial = BLOCKS[block]("c").variables[initial].start
    if initial is None:
        initial = values[0]
    assert np.max(np.abs(values - initial)) > 1e-3 * max(abs(initial), 1e-3)
    if block in ("rbf_adaptive", "bspline_wavelet_adaptive"):
        # from zero weights, learned during the run (with leakage they relax again once the error is small)
        assert values[0] == 0.0 and np.max(np.abs(values)) > 1e-3


@pytest.mark.parametrize("block", BASELINES)
def test_sensor_noise_is_seeded(block):
    text = scenario_text("constant_force_stiffness_jump", block)

    def forces(seed):
        res = cosim.run(text, {"simulation.stop": 1.0, "controller.sensor_noise": 0.5,
                               "controller.noise_seed": seed}, write_files=False)
        return res.frame["controller.f_measured"].to_numpy(), res.frame["cable.f"].to_numpy()

    a, b, c = forces(3.0), forces(3.0), forces(4.0)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])
    for measured, true in (a, c):  # the noise of the given standard deviation, on top of the true force
        assert 0.4 < np.std(measured - true) < 0.6
