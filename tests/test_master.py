"""The master: time stamps from integers, events at exact boundaries, determinism, failures that
keep what was computed, clean-up, and the algorithm options."""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import cosim
from cosim.blocks import PythonBlock, output, parameter, register_block
from cosim.runner import RunFailed

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "scenarios" / "default.toml"


@register_block("test_bad_torque")
class BadTorque(PythonBlock):
    """Emits `value` from `after` on: a torque of 1e308 N.m makes the GearTrain fail inside its
    step; with `emit_nan` = 1 it emits NaN instead, which the master's finiteness check catches."""

    VARIABLES = [parameter("after", 0.5, "s"), parameter("value", 1e308, "N.m"), parameter("emit_nan", 0.0),
                 output("tau", "N.m")]

    def compute(self, time):
        value = math.nan if self.values[self.i_emit_nan] else self.values[self.i_value]
        self.values[self.i_tau] = value if time >= self.values[self.i_after] - 1e-12 else 0.0


def bad_torque_scenario(tmp_path: Path, value: str, block: str = "test_bad_torque", emit_nan: bool = False) -> Path:
    text = DEFAULT.read_text().replace('"motor.tau -> gear.tau",', '"bad.tau -> gear.tau",')
    text = text.replace("stop = 2.0", "stop = 1.0")
    text += (f'\n[components.bad]\nblock = "{block}"\n'
             f'parameters = {{ after = 0.5, value = {value}, emit_nan = {1.0 if emit_nan else 0.0} }}\n')
    path = tmp_path / "failing.toml"
    path.write_text(text)
    return path


def leftover_extract_dirs():
    return set(glob.glob(os.path.join(tempfile.gettempdir(), "cosim-*")))


def test_time_is_step_count_times_h(tmp_path):
    result = cosim.run(DEFAULT, {"simulation.stop": 13.0, "record.variables": ["gear.x"]}, write_files=False)
    times = result.frame.index.to_numpy()
    assert len(times) == 13001
    assert times[-1] == 13.0 and np.array_equal(times, np.round(np.arange(13001) * 1e-3, 12)) and times[1900] == 1.9
    later = cosim.run(DEFAULT, {"simulation.start": 0.5, "simulation.stop": 1.5, "record.variables": ["gear.x"]},
                      write_files=False).frame.index.to_numpy()
    assert later[0] == 0.5 and later[-1] == 1.5 and len(later) == 1001 and later[400] == 0.9


def test_event_applies_at_its_boundary_and_rows_are_stamped_with_their_time(tmp_path):
    text = DEFAULT.read_text().replace("cutting = true", "cutting = false")
    text += '\n[[events]]\ntime = 1.5\nset = "cable.stiffness_scale"\nvalue = 3.0\n'
    path = tmp_path / "event.toml"
    path.write_text(text)
    frame = cosim.run(path, write_files=False).frame
    force = frame["cable.f"]
    before, at = force.loc[1.499], force.loc[1.5]
    # the position barely moves in one step: at t = 1.5 s exactly the force jumps (by less than three:
    # the layer's compliance falls threefold, the strands', the bending's and the drive's axial chain's in
    # series do not scale; measured 1.7)
    assert 1.55 < at / before < 1.9
    assert force.loc[1.498] == pytest.approx(before, rel=1e-3)


def oscillator_with(tmp_path, events: str) -> Path:
    text = OSCILLATOR.read_text().replace("../../build", str(ROOT / "build")) + events
    path = tmp_path / "conditional.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("delay", [0.0, 0.0123])
def test_a_condition_event_applies_at_the_first_boundary_where_it_holds(test_fmus, tmp_path, delay):
    """`when` over an FMU output: the run equals the unconditioned one up to the first boundary where
    the mass has swung through zero (plus the delay, rounded up to a boundary), and changes there."""
    plain = cosim.run(oscillator_with(tmp_path, ""), write_files=False).frame
    crossing = plain.index[np.argmax(plain["mass.x"].to_numpy() < 0)]
    events = (f'\n[[events]]\nwhen = "mass.x < 0 and time > 0.01"\ndelay = {delay}\nset = "spring.d"\nvalue = 40.0\n'
              '\n[[events]]\nwhen = "abs(spring.f) > 1e9"\nset = "spring.d"\nvalue = 0.0\n')  # never holds
    result = cosim.run(oscillator_with(tmp_path, events), write_files=True, output=tmp_path / "out")
    frame = result.frame
    applied = round(crossing + math.ceil(delay / 1e-4 - 1e-9) * 1e-4, 12)
    before = frame.index < applied
    assert np.array_equal(frame.loc[before, "mass.x"], plain.loc[before, "mass.x"])
    # at the boundary the damper's force changes at once (f = -(k x + d v), v ~ -1 m/s near x = 0)
    assert frame.loc[applied, "spring.f"] - plain.loc[applied, "spring.f"] > 30
    assert frame["mass.x"].iloc[-1] != pytest.approx(plain["mass.x"].iloc[-1], abs=1e-3)
    log = json.loads((tmp_path / "out" / "metadata.json").read_text())["fired_events"]
    assert len(log) == 1 and log[0]["held_s"] == pytest.approx(crossing, abs=1e-12)
    assert log[0]["applied_s"] == pytest.approx(applied, abs=1e-12) and log[0]["set"] == "spring.d"


def test_a_condition_reads_a_block_and_fires_once(tmp_path):
    """A condition over a Python block's local (the wire-stripper controller's phase) fires once, at
    the first boundary where it holds, even though it holds on afterwards."""
    scenario = ROOT / "scenarios" / "full_operation.toml"
    result = cosim.run(scenario, {"simulation.stop": 3.0}, write_files=False)
    phase = result.frame["controller.phase"]
    first_hold = phase.index[np.argmax(phase.to_numpy() >= 2)]
    assert [e["held_s"] for e in result.fired_events] == [first_hold] * 3
    rotation = result.frame["cable.rotation_speed"] if "cable.rotation_speed" in result.frame else None
    stripped = result.frame["cable.stripped_length"]
    assert stripped.loc[:first_hold].max() == 0 and stripped.iloc[-1] > 0  # the strip began with the hold
    assert rotation is None or rotation.loc[first_hold] == 5.0


def test_two_runs_are_identical_and_independent_of_hash_seed(tmp_path):
    a = cosim.run(DEFAULT, write_files=False).frame
    b = cosim.run(DEFAULT, write_files=False).frame
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    code = ("import cosim, hashlib; f = cosim.run('scenarios/default.toml', write_files=False).frame; "
            "print(hashlib.sha256(f.to_numpy().tobytes()).hexdigest(), ','.join(f.columns))")
    digests = set()
    for seed in ("0", "1", "12345"):
        env = dict(os.environ, PYTHONHASHSEED=seed)
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env,
                              timeout=300, check=True)
        digests.add(proc.stdout.strip())
    assert len(digests) == 1
    assert digests.pop().split()[0] == hashlib.sha256(a.to_numpy().tobytes()).hexdigest()


def test_fmu_step_failure_keeps_results_and_names_component(tmp_path):
    before = leftover_extract_dirs()
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")  # a file the run did not write: must survive
    with pytest.raises(RunFailed) as info:
        # 1e30 N m from t = 0.5 s: finite outputs at the communication points, then the gear train's
        # integrator gives up in its step from 0.52 s (1e308 makes its blade position non-finite at
        # once, which the master names too: test_sweep's failing runs)
        cosim.run(bad_torque_scenario(tmp_path, "1e30"), output=out)
    message = str(info.value)
    assert "component 'gear'" in message and "t = 0.52 " in message and "fmi2Error" in message
    assert "integration failed" in message  # the FMU's own log line
    frame = pd.read_parquet(out / "result.parquet")
    assert frame.index[-1] == pytest.approx(0.52) and len(frame) == 521
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["status"] == "failed" and "gear" in meta["error"]
    assert (out / "notes.txt").read_text() == "mine"
    assert leftover_extract_dirs() <= before  # FMUs freed and their folders removed


def test_nan_output_is_caught(tmp_path):
    with pytest.raises(RunFailed) as info:
        cosim.run(bad_torque_scenario(tmp_path, "1.0", emit_nan=True), write_files=False)
    assert "component 'bad'" in str(info.value) and "non-finite" in str(info.value)
    assert info.value.result.frame.index[-1] == pytest.approx(0.5)


def test_cli_failure_exit_code_1(tmp_path):
    scenario = bad_torque_scenario(tmp_path, "1e308", block="test_master:BadTorque")  # a user's own block
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parent))
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(scenario), "-o", str(tmp_path / "cli")],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "simulation failed" in proc.stderr and (tmp_path / "cli" / "result.parquet").is_file()


def test_cli_run_writes_results_and_figures(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(DEFAULT), "-o", str(tmp_path / "r"),
                           "--plot", "--set", "simulation.stop=0.5", "--set", "cable.cutting=false"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "real-time factor" in proc.stdout
    for name in ("result.parquet", "metadata.json", "force.png", "position.png", "voltage.png", "current.png"):
        assert (tmp_path / "r" / name).is_file(), name
    frame = cosim.results.read_frame(tmp_path / "r")
    assert frame.index[-1] == pytest.approx(0.5) and frame.attrs["units"]["cable.f"] == "N"
    meta = json.loads((tmp_path / "r" / "metadata.json").read_text())
    assert meta["overrides"] == {"simulation.stop": 0.5, "cable.cutting": False}
    assert set(meta["fmus"]) == {"motor", "gear", "cable"} and all(len(v["sha256"]) == 64 for v in meta["fmus"].values())


def test_csv_output(tmp_path):
    result = cosim.run(DEFAULT, {"simulation.stop": 0.1}, output=tmp_path, fmt="csv")
    frame = pd.read_csv(tmp_path / "result.csv", index_col="time")
    assert np.allclose(frame.to_numpy(), result.frame.to_numpy(), rtol=1e-12, atol=0)


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("extrapolation", [0, 1, 2])
def test_algorithms_agree_with_each_other(algorithm, extrapolation):
    base = cosim.run(DEFAULT, {"simulation.stop": 1.5, "simulation.step": 1e-4, "cable.cutting": False},
                     write_files=False).frame["cable.f"]
    frame = cosim.run(DEFAULT, {"simulation.stop": 1.5, "simulation.algorithm": algorithm,
                                "simulation.extrapolation": extrapolation, "cable.cutting": False},
                      write_files=False).frame
    reference = base.to_numpy()[::10]  # the 0.1 ms run at the 1 ms communication points
    assert len(reference) == len(frame)
    assert np.max(np.abs(frame["cable.f"].to_numpy() - reference)) < 0.02 * base.max()


@pytest.mark.parametrize("model, force_tolerance", [("ServoMotor", 0.002)])
def test_multirate_plant_component_every_second_step(model, force_tolerance):
    """A plant FMU stepping every second macro step, against the single-rate run: the blade position
    within 3 um, the cut within 0.2 %, the contact force within a fraction of its peak while the feed
    runs (measured 0.07 % for the motor). Once the blade is held, the contact unloads elastically and the
    force follows the micrometre differences in position and groove. (The gear train feeds its blade
    position through from the force, so it cannot step at a multiple: test_multirate_that_cannot_work_is_refused.)"""
    base = cosim.run(DEFAULT, {"simulation.stop": 1.5}, write_files=False).frame
    text = DEFAULT.read_text().replace(f'fmu = "{model}"', f'fmu = "{model}"\nstep_multiple = 2')
    frame = cosim.run(text, {"simulation.stop": 1.5}, write_files=False).frame
    time = frame.index.to_numpy()
    feeding = time < 1.3
    force_error = np.abs(frame["cable.f"] - base["cable.f"]).to_numpy()
    assert 0 < np.max(force_error[feeding]) < force_tolerance * base["cable.f"].max()
    # (but for the few steps at the start where the nut's 50 um play is taken up, a step apart)
    position_error = np.abs(frame["gear.x"] - base["gear.x"]).to_numpy()
    assert np.max(position_error[time > 0.005]) < 3e-6 and np.max(position_error) < 25.1e-6
    assert frame["cable.cut_depth"].iloc[-1] == pytest.approx(base["cable.cut_depth"].iloc[-1], rel=2e-3)


@pytest.mark.parametrize("component, extra, expected", [
    ("cable", "", "feeds inputs through"),  # evaluated at every communication point
    ("gear", "", "feeds inputs through"),  # its blade position feeds through from the force
    ("controller", "", "sample_period"),  # a block is sampled
    ("motor", "stop = 2.001", "not a whole number"),  # its last step would overrun the stop time
])
def test_multirate_that_cannot_work_is_refused(tmp_path, component, extra, expected):
    from cosim.checks import ScenarioError

    text = DEFAULT.read_text().replace(f"[components.{component}]", f"[components.{component}]\nstep_multiple = 2")
    if extra:
        text = text.replace("stop = 2.0", extra)
    with pytest.raises(ScenarioError) as info:
        cosim.load(text)
    assert info.value.key == f"components.{component}.step_multiple" and expected in str(info.value)


def test_gauss_seidel_order_is_derived_from_the_graph():
    structure = cosim.load(DEFAULT)
    # inside the loop only the torn connection orders the stepping: the cable steps from the pair solved
    # at t_k, the gear train (taking the torn force) after it
    assert structure.order == ["motor", "cable", "gear", "controller"]
    # the blade position feeds through from the force (the axial chain), the force from the position:
    # an algebraic loop of two FMUs, torn at the force into the gear train, evaluated before the block
    assert structure.feedthrough_order == ["gear", "cable", "controller"]
    (loop,) = structure.algebraic_loops
    assert loop.members == ("gear", "cable") and [str(c) for c in loop.tear] == ["cable.f -> gear.f"]
    assert str(loop) == "gear.x -> cable.x -> cable.f -> gear.f -> gear.x"


def test_algebraic_loop_is_solved_at_every_communication_point(tmp_path):
    """The gear train's compliant axial chain (6e6 N/m) pressed into a linear spring twice as stiff
    (1.2e7 N/m): the blade position feeds through from the force, the force from the position. At
    every recorded instant the loop is closed — the force the gear train's nut carries is the spring's
    force plus the carriage friction at the recorded speed — and the position is the chain's under it,
    so the pair is the fixed point f = k (x(f) - surface), here also solved by Brent's method."""
    from scipy.optimize import brentq
    from conftest import fmu
    spring = fmu("UnilateralSpring")
    text = f"""
connections = ["gear.x -> spring.x", "gear.v -> spring.v", "spring.f -> gear.f"]
[simulation]
stop = 0.02
step = 1e-3
algorithm = "jacobi"
[components.gear]
fmu = "GearTrain"
parameters = {{ x_start = 1.1e-3, tau = 0.0 }}
[components.spring]
fmu = "{spring}"
parameters = {{ k = 1.2e7 }}
[record]
variables = ["gear.x", "gear.v", "gear.phi", "gear.nut_force", "gear.transmission_error", "gear.axial_stiffness",
             "spring.f"]
"""
    frame = cosim.run(text, write_files=False).frame
    k_axial = frame["gear.axial_stiffness"].iloc[0]
    assert k_axial == pytest.approx(6.0e6, rel=0.01)
    lever = 2e-3 / (2 * np.pi)
    for _, row in frame.iloc[1::4].iterrows():
        friction = 20.0 * row["gear.v"] + 1.0 * np.tanh(row["gear.v"] / 5e-6)  # carriage: viscous and Coulomb
        assert row["gear.nut_force"] == pytest.approx(row["spring.f"] + friction, rel=1e-9)
        # the gear side of the chain at this instant (rigid chain less the mesh's transmission error)
        gear_side = 1.1e-3 + lever * (row["gear.phi"] / 10 - row["gear.transmission_error"] / 0.05)

        def residual(f):
            nut = f + friction
            x = gear_side - 5e-5 / 2 * np.tanh(nut / 0.5) - nut / k_axial
            return 1.2e7 * max(x - 1e-3, 0.0) - f

        assert row["spring.f"] == pytest.approx(brentq(residual, 0.0, 2000.0, xtol=1e-12), rel=1e-8)
        assert row["spring.f"] > 300.0  # 100 um into the spring, less the chain's give and the play


# ---- the extrapolation of inputs, against independent computations -------------------------------

OSCILLATOR = ROOT / "tests" / "models" / "oscillator.toml"


def test_the_scalar_loop_solver_does_not_crawl_at_a_kink_next_to_the_solution():
    """A contact barely touching: the loop's map G is flat at the fixed point (the force hardly changes
    with itself) but kinks steeply within the Jacobian's probe step. Newton with the probe's slope
    moves by 1e-16 per iteration and gives up; the solver must take the substitution step the local
    slope calls for, and converge (measured on the full operation, 3.1 mm insulation, seed 2)."""
    from types import SimpleNamespace

    from cosim.loops import LOOP_ATOL, LOOP_RTOL, LoopSolver

    fixed_point = 0.029863925817584
    kink = fixed_point + 1e-9  # inside the forward-difference probe (1e-7 relative ~ 3e-9)
    calls = []

    def residual(value, plan, time):
        calls.append(value)
        g = fixed_point if value <= kink else fixed_point - 8.3e3 * (value - kink)
        return g - value

    solver = SimpleNamespace(_loop_residual=residual)
    solver._loop_failed = lambda plan, time, r, reason="": pytest.fail(f"did not converge: residual {r}")
    plan = SimpleNamespace(guess=np.array([fixed_point + 4.7e-12]))
    LoopSolver._solve_scalar_loop(solver, plan, 2.001)
    solution, evaluations = calls[-1], len(calls)  # the members are left evaluated at the solution
    assert abs(residual(solution, plan, 0.0)) <= LOOP_RTOL * fixed_point + LOOP_ATOL
    assert evaluations < 12


def mean_of_lagrange_extrapolation(order: int, m: int) -> list[float]:
    """Weights of y_k, y_k-1, ... in the mean over [0, m] (in macro steps) of the polynomial through
    the last order + 1 values: each Lagrange basis polynomial fitted and integrated by numpy."""
    from numpy.polynomial import polynomial as P

    nodes = -np.arange(order + 1.0)
    weights = []
    for j in range(order + 1):
        basis = P.polyfit(nodes, np.eye(order + 1)[j], order)
        antiderivative = P.polyint(basis)
        weights.append(float((P.polyval(m, antiderivative) - P.polyval(0.0, antiderivative)) / m))
    return weights


@pytest.mark.parametrize("m", [1, 2, 3])
@pytest.mark.parametrize("order", [0, 1, 2])
def test_extrapolation_weights_are_the_mean_of_the_extrapolation_polynomial(order, m):
    from cosim.master import extrapolation_weights

    expected = mean_of_lagrange_extrapolation(order, m) + [0.0] * (2 - order)
    assert extrapolation_weights(order, m) == pytest.approx(expected, abs=1e-13)


def oscillator_recursion(extrapolation: int, multiple: int, n: int, H: float, k=100.0, d=1.0, mass=1.0, x0=0.1,
                         fresh: bool = False):
    """The oscillator scenario's co-simulation written out: the spring's force feeds through at
    every communication point; the mass steps over `multiple` macro steps with the mean of the
    extrapolated force (fewer past values at the start: lower order), which it integrates exactly
    (a constant force: a parabola), and its new state is known at the end of that step — held
    until then. With `fresh` (Gauss-Seidel, the spring stepped first) the spring steps on the
    extrapolated position and speed and the mass takes the force that gives as it is: a fresh input
    is never extrapolated. Rows (x, v, f) at t_0 .. t_n."""
    x, v = x0, 0.0  # what the master knows of the mass
    state = (x, v)  # the mass's own state
    f = -(k * x + d * v)
    history, rows = [], []
    for step in range(n):
        rows.append((x, v, f))
        history.append((x, v, f))
        order = min(extrapolation, step)
        if fresh:
            weights = mean_of_lagrange_extrapolation(order, 1)  # the spring's own step of one H
            mean_x = sum(w * history[step - j][0] for j, w in enumerate(weights))
            mean_v = sum(w * history[step - j][1] for j, w in enumerate(weights))
            stepped_force = -(k * mean_x + d * mean_v)
        if step % multiple == 0:
            if fresh:
                force = stepped_force
            else:
                weights = mean_of_lagrange_extrapolation(order, multiple)
                force = sum(w * history[step - j][2] for j, w in enumerate(weights))
            h = multiple * H
            state = (state[0] + state[1] * h + force * h * h / (2 * mass), state[1] + force * h / mass)
        if (step + 1) % multiple == 0:
            x, v = state
        f = -(k * x + d * v)
    rows.append((x, v, f))
    return np.array(rows)


@pytest.mark.parametrize("multiple", [1, 2, 3])
@pytest.mark.parametrize("extrapolation", [0, 1, 2])
@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel", "gauss-seidel, spring first"])
def test_the_master_steps_the_oscillator_as_written_out(test_fmus, algorithm, extrapolation, multiple):
    """Every piece of a macro step — history, extrapolation weights and order at the start, the
    multi-rate step, feed-through at the communication point, recording — against the recursion
    written out above, on two FMUs whose integration is exact for a held input."""
    H, n = 5e-3, 210  # a whole number of steps of every multiple
    text = OSCILLATOR.read_text().replace('fmu = "../../build/test_fmus/Mass.fmu"',
                                          f'fmu = "../../build/test_fmus/Mass.fmu"\nstep_multiple = {multiple}')
    # an event inside the mass's multi-rate step (it sets d to its own value): the master re-reads
    # only the components at their communication points, so nothing changes
    text += f'\n[[events]]\ntime = {101 * H!r}\nset = "spring.d"\nvalue = 1.0\n'
    fresh = algorithm.endswith("spring first")
    if fresh:
        text = text.replace('algorithm = "gauss-seidel"', 'algorithm = "gauss-seidel"\norder = ["spring", "mass"]')
    scenario = OSCILLATOR.with_name(f"oscillator_{algorithm.replace(' ', '_')}_{extrapolation}_{multiple}.toml")
    scenario.write_text(text)
    try:
        frame = cosim.run(scenario, {"simulation.stop": n * H, "simulation.step": H,
                                     "simulation.algorithm": algorithm.split(",")[0],
                                     "simulation.extrapolation": extrapolation}, write_files=False).frame
    finally:
        scenario.unlink()
    expected = oscillator_recursion(extrapolation, multiple, n, H, fresh=fresh)
    actual = frame[["mass.x", "mass.v", "spring.f"]].to_numpy()
    scale = np.max(np.abs(expected), axis=0)
    assert np.max(np.abs(actual - expected) / scale) < 1e-10
    if extrapolation:  # the extrapolation matters at this step: a hold gives another trajectory
        held = oscillator_recursion(0, multiple, n, H, fresh=fresh)
        assert np.max(np.abs(held - expected) / scale) > 1e-4


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_gauss_seidel_hands_on_fresh_outputs_and_jacobi_those_of_t_k(algorithm):
    """The motor, which does not feed through, steps with the gear's speed of t_k and records it one
    row later, with either algorithm. The gear train feeds through (its blade position from the force),
    so at every communication point it is evaluated with the new inputs and records them: its recorded
    torque is the motor's of the same row. What it stepped with differs: Gauss-Seidel steps it after
    the motor, with the new torque of t_k+1, Jacobi with that of t_k — the runs part."""
    frame = cosim.run(DEFAULT, {"simulation.stop": 0.3, "simulation.algorithm": algorithm}, write_files=False).frame
    other = cosim.run(DEFAULT, {"simulation.stop": 0.3, "simulation.algorithm":
                                "jacobi" if algorithm == "gauss-seidel" else "gauss-seidel"}, write_files=False).frame
    torque, torque_in = frame["motor.tau"].to_numpy(), frame["gear.tau"].to_numpy()
    speed, speed_in = frame["gear.w"].to_numpy(), frame["motor.w"].to_numpy()
    assert np.array_equal(speed_in[1:], speed[:-1])
    assert np.array_equal(torque_in, torque)
    assert np.max(np.abs(np.diff(torque))) > 1e-4  # the torque changes from step to step: the test can tell
    assert np.max(np.abs(frame["gear.w"].to_numpy() - other["gear.w"].to_numpy())) > 1e-3


def test_block_outputs_are_held_never_extrapolated():
    """A sampled block's output reaches an FMU as it was sampled, whatever the extrapolation order:
    the motor's voltage during step k is the controller's u at t_k (recorded as the motor's input at
    t_k+1)."""
    for extrapolation in (1, 2):
        frame = cosim.run(DEFAULT, {"simulation.stop": 0.5, "simulation.extrapolation": extrapolation},
                          write_files=False).frame
        u, applied = frame["controller.u"].to_numpy(), frame["motor.u"].to_numpy()
        assert np.array_equal(applied[1:], u[:-1]) and np.ptp(u) > 1.0


class _Closing:
    def __init__(self, name, error=None):
        self.name, self.error, self.closed = name, error, False

    def close(self):
        self.closed = True
        if self.error:
            raise self.error


def test_close_closes_every_component_and_reports_every_failure():
    from cosim.master import Execution

    first, second = RuntimeError("first"), RuntimeError("second")
    components = [_Closing("a"), _Closing("b", first), _Closing("c"), _Closing("d", second)]
    execution = Execution.__new__(Execution)  # only close() is under test: no structure needed
    execution.components = components
    problems = execution.close()  # a teardown failure costs no result: reported, never raised
    assert problems == ["b: closing failed: first", "d: closing failed: second"]
    assert all(c.closed for c in components)
    execution.components = [_Closing("e")]
    assert execution.close() == []
