"""Force controllers co-simulated with the drive: the control laws' own claims (docs/design.md's formulas)
on the environment they assume — a linear spring behind the cable's surface (the UnilateralSpring test
model in place of the CablePlant) — and the full operation on the physical cable. Checked against the
formulas and the environment's own stiffness output, never against stored numbers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import cosim
from conftest import hand_set, on_linear_spring
from test_cable_plant import CUT_PER_LENGTH, chord
from cosim.stats import wilson_interval
from cosim.wirestripper.study import compare, controller_names, format_table, with_controller

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
JUMP = SCENARIOS / "constant_force_stiffness_jump.toml"


def with_block(path: Path, block: str) -> str:
    return path.read_text().replace('block = "rls_impedance"', f'block = "{block}"')


@pytest.fixture(scope="module")
def jump_runs():
    """The constant-force scenario with its tenfold stiffness step, on the linear spring."""
    # without the nut's play, a nonlinearity the laws do not model (it shifts the surface the encoder
    # locates at first contact by up to half the play: test_control_laws.py); the axial chain stays
    # the general impedance's fixed k̂_env is the spring's 5e4 N/m (the formula's premise: no error before
    # the step); the RLS starts from a prior twice too stiff (one fifteen times too stiff, the cable's
    # default, makes the spring's loading look like a yielding dent: test_control_laws.py)
    priors = {"rls_impedance": {"controller.k_env_initial": 1e5}, "general_impedance": {"controller.k_env_initial": 5e4}}
    # with their hand-set gains, designed on this spring (the equal tuning's are the physical cable's)
    return {block: cosim.run(on_linear_spring(with_block(JUMP, block)),
                             {"gear.nut_play": 0.0, **prior, **hand_set(block),
                              "record.variables": ["cable.*", "controller.*", "gear.x", "gear.axial_stiffness", "reference.*"]},
                             write_files=False)
            for block, prior in priors.items()}


def steady(frame, column, t0=3.5, t1=4.0):
    return float(frame[column].loc[t0:t1].mean())


def test_rls_removes_the_steady_error_after_a_tenfold_stiffness_step(jump_runs):
    frame = jump_runs["rls_impedance"].frame
    f_ref = 20.0
    assert frame["cable.contact_stiffness"].loc[3.0] > 9 * frame["cable.contact_stiffness"].loc[1.9]  # the step
    assert abs(steady(frame, "cable.f") - f_ref) < 0.01 * f_ref
    assert abs(steady(frame, "cable.f", 1.5, 1.99) - f_ref) < 0.01 * f_ref  # and before it


def seen_stiffness(frame, t0, t1=None):
    """What a controller reading the motor-shaft encoder can identify: the environment in series with
    the drive's axial chain (GearTrain.axial_stiffness), at t0 (or the mean over t0..t1)."""
    k_env = frame["cable.contact_stiffness"].loc[t0] if t1 is None else steady(frame, "cable.contact_stiffness", t0, t1)
    k_axial = frame["gear.axial_stiffness"].iloc[0]
    return 1.0 / (1.0 / k_env + 1.0 / k_axial)


def test_rls_estimate_converges_to_the_stiffness_the_encoder_sees(jump_runs):
    frame = jump_runs["rls_impedance"].frame
    for t in (1.9, 3.9):  # before and after the step: the spring in series with the drive's 6e6 N/m
        assert frame["controller.k_env_estimate"].loc[t] == pytest.approx(seen_stiffness(frame, t), rel=0.02)


def test_general_impedance_keeps_the_steady_error_of_the_formula(jump_runs):
    """(f − f_r)/f_r = k/(k + k_env) · (k_env/k̂_env − 1), docs/design.md."""
    run = jump_runs["general_impedance"]
    frame = run.frame
    f_ref, k_hat = 20.0, 5e4  # f_r of the scenario; k_env_initial as set
    k = run.structure.start_value("controller.k_impedance")  # its default (the equal tuning's)
    k_env = seen_stiffness(frame, 3.5, 4.0)  # the environment as the encoder-side law sees it
    predicted = k / (k + k_env) * (k_env / k_hat - 1)
    measured = (steady(frame, "cable.f") - f_ref) / f_ref
    assert predicted > 0.02  # a real error on a tenfold step (17.6 % with the hand-set k = 1e4 N/m)
    assert measured == pytest.approx(predicted, rel=0.10)
    # before the step k_env = k̂_env: no error
    assert abs(steady(frame, "cable.f", 1.5, 1.99) - f_ref) < 0.01 * f_ref


def test_metrics_of_the_jump_run(jump_runs):
    rls, general = jump_runs["rls_impedance"].metrics, jump_runs["general_impedance"].metrics
    assert abs(rls["steady_state_error_pct"]) < 1.0 < general["steady_state_error_pct"]
    assert rls["settling_time_5pct_s"] < 1.0 and np.isnan(general["settling_time_5pct_s"])
    # the RLS estimate is the stiffness the encoder sees, the spring's in series with the drive's axial
    # chain: 7.7 % below the 5e5 N/m spring after the step (test above)
    assert rls["stiffness_error_pct"] < 10.0 and general["stiffness_error_pct"] > 80.0
    # the general impedance's rise takes until after the jump on the spring: over the whole phase it is
    # the worse, after its late rise its RMSE covers only its steady error
    assert rls["rise_time_s"] < general["rise_time_s"] and rls["force_rmse_phase_N"] < general["force_rmse_phase_N"]
    assert rls["jump_peak_force_N"] > 150  # the tenfold spike of the plant itself (physics)


@pytest.mark.parametrize("scenario", ["sine_force_stiffness_jump", "ramp_force_stiffness_jump"])
def test_rls_tracks_moving_references_after_the_jump(scenario):
    frame = cosim.run(on_linear_spring((SCENARIOS / f"{scenario}.toml").read_text()),
                      {"controller.k_env_initial": 1e5, **hand_set("rls_impedance")}, write_files=False).frame
    window = frame.loc[3.0:4.0]
    error = window["cable.f"] - window["reference.value"]
    assert np.sqrt(np.mean(error ** 2)) < 0.05 * window["reference.value"].mean()


def test_the_nominal_full_operation_cuts_the_ring_strips_and_dents_a_crown_at_the_hold():
    """The README's nominal run (RLS impedance, the depth stop told the true thickness): cut through all
    around, 100 mm stripped, released. The depth stop holds the feed 25 um short of the measured thickness
    by the encoder, but the drive's axial chain deflects under the chord's 60 N cut and the hold overshoots:
    the blade reaches the crown under it (the head's start angle) within the hold's first 10 ms and dents
    it 20.0 um, beyond the 10 um limit; the ring cut and the pull add no dent (measured)."""
    result = cosim.run(SCENARIOS / "full_operation.toml", {"record.variables": ["cable.*", "controller.phase", "gear.x"]},
                       write_files=False)
    m, frame = result.metrics, result.frame
    assert m["residue_max_m"] <= 50e-6 and m["cut_through_fraction"] == 1.0 and m["strip_state"] == 2
    assert m["stripped_length_m"] == pytest.approx(0.1, abs=1e-5) and 0 < m["efficiency_m_per_min"]
    assert frame["gear.x"].iloc[-1] == pytest.approx(0.0, abs=1e-4)  # released and returned
    phases = frame["controller.phase"].to_numpy()
    assert list(dict.fromkeys(phases)) == [0.0, 1.0, 2.0, 3.0]  # approach, force, hold, retract
    hold = frame.index[np.argmax(phases >= 2)]
    damage = frame["cable.conductor_damage"]
    assert damage.loc[:hold - 1e-3].max() == 0.0                      # no dent before the hold
    assert damage.loc[hold + 0.02] == damage.iloc[-1]                   # all of it within the hold's 20 ms
    assert 10e-6 < m["conductor_damage_m"] < 30e-6 and m["success"] == 0.0
    assert m["worst_dent_angle_rad"] == pytest.approx(0.0, abs=1e-9)    # the crown under the head's start


@pytest.fixture(scope="module")
def full_runs():
    """Every controller on the nominal cable's full operation, with the depth stop."""
    return {controller: cosim.run(with_controller(SCENARIOS / "full_operation.toml", controller),
                                  {"record.variables": ["cable.*", "controller.*", "gear.x", "motor.u"]},
                                  write_files=False)
            for controller in controller_names()}


@pytest.mark.parametrize("controller", controller_names())
def test_every_controller_runs_the_full_operation(controller, full_runs):
    """On the nominal cable, told its true thickness, every controller approaches, cuts to the depth stop,
    holds while the head turns the ring cut, and the pull strips 100 mm; then it retracts. In the
    insulation the force never exceeds the cut's force per length over the engaged edge (times the
    cable's 5 % unevenness). The ring is cut through all around; the strands are dented only where the
    blade reached a crown, a feed that overshoots the stop onto the crown under the blade (measured on the
    nominal cable with the equal-tuning gains: 0 um for the general impedance and the sliding mode, 2.6 um
    the RBF network, 9.7 um fuzzy PID, 12.0 um PID, 20.0 um the RLS impedance, 22.6 um the B-spline wavelet
    network: the last three fail the 10 um limit)."""
    result = full_runs[controller]
    frame, m = result.frame, result.metrics
    assert result.ok and frame.index[-1] == 13.0
    assert list(dict.fromkeys(frame["controller.phase"])) == [0.0, 1.0, 2.0, 3.0]
    assert m["residue_max_m"] <= 50e-6 and m["cut_through_fraction"] == 1.0
    assert m["strip_state"] == 2 and m["stripped_length_m"] == pytest.approx(0.1, abs=1e-5)
    assert m["success"] == float(m["conductor_damage_m"] <= 10e-6)
    in_insulation = frame["cable.layer"].to_numpy() == 1
    on_layer = frame["cable.f"].to_numpy()[in_insulation]
    engaged = frame["cable.engaged_length"].to_numpy()[in_insulation]
    assert np.all(on_layer <= (1 + 0.05) * CUT_PER_LENGTH * engaged * (1 + 1e-9))
    if m["conductor_damage_m"] > 0:   # a dent only where the blade met a crown
        assert frame["cable.layer"].max() == 2
    assert abs(frame["gear.x"].iloc[-1]) < 1e-4  # back at the start


def test_the_rls_controller_cuts_without_chatter(full_runs):
    """Steady cutting: the RLS controller's voltage never jumps from one limit to the other, and its
    force's jitter while the cut advances (the change from one sample to the next: what chatter adds; the
    chord's growth and the material's unevenness are slow) is within the baselines'."""
    rls = full_runs["rls_impedance"].metrics
    assert rls["voltage_reversals_per_s"] == 0.0
    baselines = [run.metrics for name, run in full_runs.items() if name != "rls_impedance"]
    assert rls["cut_force_jitter_N"] <= max(m["cut_force_jitter_N"] for m in baselines)


def test_the_phases_and_the_efficiency_follow_each_controller(full_runs):
    """The ring cut starts when the feed holds (a condition event), the pull 0.6 s later, and the release
    once the insulation is off (another: the cable's strip_state), so the operation time is each
    controller's own: the release 4.6 s after the hold (0.6 s of ring cut, 100 mm at 25 mm/s)."""
    for run in full_runs.values():
        frame = run.frame
        hold = frame.index[np.argmax(frame["controller.phase"].to_numpy() >= 2)]
        held = [e["held_s"] for e in run.fired_events]
        assert held[:3] == pytest.approx([hold] * 3, abs=1e-9) and held[3] == pytest.approx(hold + 4.6, abs=2e-3)
        assert frame["cable.stripped_length"].loc[:hold + 0.6].max() == 0.0
        release = frame.index[np.argmax(frame["controller.phase"].to_numpy() == 3)]
        assert release == pytest.approx(hold + 4.6, abs=2.5e-3)
    efficiencies = {round(run.metrics["efficiency_m_per_min"], 4) for run in full_runs.values()}
    assert len(efficiencies) > 1


@pytest.mark.parametrize("controller", ["rls_impedance", "pid_force"])
def test_a_force_threshold_on_the_identified_cut_force_detects_the_strands_only_once_dented(controller):
    """No depth stop: the controller cuts until the force exceeds the cut force it identified (carried to
    the blade's depth over the chord the edge engages; the RLS controller: its environment model's
    largest threshold, the others: the running mean of the force per chord) by the margin, and holds.
    The round crowns bear a few newtons at a 10 um dent (tests/test_cable_plant.py), a fraction of the
    margin on a 60 N cut: the detection fires, on the strands, only once a crown is dented far beyond the
    10 um limit. Measured on the nominal cable: 130-145 um. The identified cut force is the running mean's
    within 10 %; the RLS model's threshold, identified at shallower depths where the dent zones at the
    chord's ends weigh more and carried over by the chord, comes out some 26 % low (measured)."""
    result = cosim.run(with_controller(SCENARIOS / "full_operation.toml", controller),
                       {"controller.insulation_thickness_measured": 0.0,
                        "record.variables": ["cable.*", "controller.*"]}, write_files=False)
    frame, m = result.frame, result.metrics
    hold = int(np.argmax(frame["controller.phase"].to_numpy() == 2))
    assert hold > 0 and frame["cable.layer"].iloc[hold] == 2  # held on the conductor
    threshold = frame["controller.cut_force_estimate"].iloc[hold]
    depth = frame["cable.cut_depth"].iloc[hold]
    if controller == "rls_impedance":
        assert 0.6 < threshold / (CUT_PER_LENGTH * chord(depth)) < 0.85
    else:
        assert threshold == pytest.approx(CUT_PER_LENGTH * chord(depth), rel=0.1)  # the cut's force at that depth
    assert frame["cable.f"].iloc[hold] > 1.5 * threshold > frame["cable.f"].iloc[hold - 1]  # detect_samples = 1
    through = int(np.argmax(frame["cable.layer"].to_numpy() == 2))  # the edge first on a crown
    assert hold >= through + 2   # the crown's few newtons are not felt at once: the blade presses on
    assert m["conductor_damage_m"] > 50e-6 and m["success"] == 0.0


@pytest.mark.parametrize("controller", ["rls_impedance", "pid_force"])
def test_the_supervisor_identifies_the_groove_and_ends_at_the_strands(controller):
    """The identification-based stop on the physical cable: its cut-force estimate is the cut's over the
    chord; its probe's line puts the groove bottom 5-30 um short of the one the cable reports (cut + dent;
    measured 16 um): reloaded, the edge's contact over the chord stiffens as the chord's ends engage, so a
    line's intercept falls before the bottom (a straight edge on a flat groove gave 2 um). At the study's
    sigma (168 um) the bound lies past the strands, so it ends there, by its force margin — which, on round
    crowns, fires only far past the 10 um limit (measured 136-141 um)."""
    result = cosim.run(with_controller(SCENARIOS / "full_operation.toml", controller),
                       {"controller.supervise": 1.0, "record.variables": ["cable.*", "controller.*"]},
                       write_files=False)
    frame, m = result.frame, result.metrics
    state = frame["controller.supervisor_state"].to_numpy()
    first_place = int(np.argmax(state == 4.0))  # the first probe's estimate is published here
    assert first_place > 0
    row = frame.iloc[first_place]
    groove = row["cable.cut_depth"] + row["cable.plastic_depth"]
    assert 5e-6 < groove - row["controller.groove_depth_estimate"] < 30e-6
    assert 5e-6 < row["controller.residue_estimate"] - row["cable.residue"] < 30e-6
    assert row["controller.cut_force_estimate"] == pytest.approx(CUT_PER_LENGTH * chord(groove), rel=0.1)
    assert m["residue_max_m"] <= 50e-6 and m["conductor_damage_m"] > 50e-6 and m["success"] == 0.0


@pytest.mark.parametrize("environment", ["linear spring", "physical cable"])
def test_rls_identification_under_half_a_newton_of_noise(environment):
    """Constant force with the tenfold jump under 0.5 N of load-cell noise (first contact at 5 σ):
    the variance-driven forgetting stays at or above 0.99 in steady state before and after the jump,
    on the linear spring and on the physical cable (whose dent, elastic-plastic, is not the model's
    spring); on the spring the estimate is the stiffness the encoder sees."""
    text = with_block(JUMP, "rls_impedance")
    overrides = {"controller.sensor_noise": 0.5, "controller.contact_force": 2.5,
                 "record.variables": ["cable.*", "controller.*", "gear.axial_stiffness"]}
    if environment == "linear spring":
        text = on_linear_spring(text)
        overrides.update({"gear.nut_play": 0.0, "controller.k_env_initial": 1e5})
    frame = cosim.run(text, overrides, write_files=False).frame
    for t0, t1 in ((1.5, 1.99), (3.0, 4.0)):
        assert frame["controller.forgetting_factor"].loc[t0:t1].min() >= 0.99
        if environment == "linear spring":
            assert frame["controller.k_env_estimate"].loc[t1] == pytest.approx(seen_stiffness(frame, t1), rel=0.05)


def test_the_stop_rule_fires_in_the_constant_force_scenario():
    """The paper's stop rule on the physical cable: identification stops once the force holds f_r,
    resumes at the stiffness jump."""
    frame = cosim.run(JUMP, write_files=False).frame
    identifying = frame["controller.identifying"]
    assert identifying.loc[:1.99].min() == 0.0  # it stopped before the jump
    stopped = identifying.loc[:1.99].idxmin()
    assert abs(frame["cable.f"].loc[stopped - 0.1:stopped].mean() - 20.0) < 0.1
    assert identifying.loc[2.0:2.1].max() == 1.0  # and resumed after it


def test_sensor_options_are_honoured():
    text = on_linear_spring(with_block(JUMP, "rls_impedance"))  # a steady force to measure the sensor on
    base = cosim.run(text, {"simulation.stop": 1.2}, write_files=False).frame
    noisy = cosim.run(text, {"simulation.stop": 1.2, "controller.sensor_noise": 0.5, "controller.noise_seed": 3,
                             "controller.quantization": 0.1, "controller.sensor_filter_tau": 0.0},
                      write_files=False).frame
    measured = noisy["controller.f_measured"].loc[0.8:1.2].to_numpy()
    assert np.allclose(measured / 0.1, np.round(measured / 0.1), atol=1e-9)  # quantized
    residual = measured - noisy["cable.f"].loc[0.8:1.2].to_numpy()
    assert 0.3 < np.std(residual) < 0.7  # the noise of the given standard deviation
    again = cosim.run(text, {"simulation.stop": 1.2, "controller.sensor_noise": 0.5, "controller.noise_seed": 3,
                             "controller.quantization": 0.1}, write_files=False).frame
    assert np.array_equal(again.to_numpy(), noisy.to_numpy(), equal_nan=True)  # seeded
    filtered = cosim.run(text, {"simulation.stop": 1.2, "controller.sensor_noise": 0.5, "controller.noise_seed": 3,
                                "controller.sensor_filter_tau": 0.01}, write_files=False).frame
    smooth = filtered["controller.f_measured"].loc[0.8:1.2].to_numpy() - filtered["cable.f"].loc[0.8:1.2].to_numpy()
    assert np.std(np.diff(smooth)) < 0.5 * np.std(np.diff(residual))
    slow = cosim.run(text, {"simulation.stop": 1.2, "controller.sample_period": 0.005}, write_files=False).frame
    u = slow["controller.u"].to_numpy()
    changes = np.nonzero(np.diff(u))[0] + 1
    assert len(changes) and np.all(changes % 5 == 0)  # the voltage changes only every 5th step
    assert not base.equals(noisy)


@pytest.mark.parametrize("successes, n", [(19, 20), (0, 10), (10, 10), (7, 13), (1, 140)])
def test_wilson_interval_is_the_score_interval(successes, n):
    """scipy's interval against the Wilson score formula written out (z = Φ⁻¹(0.975))."""
    z = 1.959963984540054
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo, hi = wilson_interval(successes, n)
    assert lo == pytest.approx(max(0.0, centre - half), abs=1e-12)
    assert hi == pytest.approx(min(1.0, centre + half), abs=1e-12)


def test_compare_makes_the_table(tmp_path):
    comparison = compare(JUMP, n=3, seed=1, controllers=["rls_impedance", "general_impedance"], executor="serial",
                         folder=tmp_path / "cmp", progress=False)
    runs, table = comparison.runs, comparison.table
    assert len(runs) == 6 and set(table.controller) == {"rls_impedance", "general_impedance"}
    # the same cable for both controllers in each trial, a different one in each trial
    by_trial = runs.groupby("point")["cable.insulation_thickness"].nunique()
    assert (by_trial == 1).all() and runs["cable.insulation_thickness"].nunique() == 3
    assert sorted(runs.seed.unique()) == [1, 2, 3]  # the cable's seed is the trial number + 1
    general = table.set_index("controller").loc["general_impedance"]
    assert 0.0 <= general.wilcoxon_p_rmse_vs_rls <= 1.0
    from cosim.stats import paired_wilcoxon

    rls = runs[runs.variant == "rls_impedance"].set_index("point").force_rmse_N
    gen = runs[runs.variant == "general_impedance"].set_index("point").force_rmse_N
    assert general.wilcoxon_p_rmse_vs_rls == paired_wilcoxon(rls, gen.loc[rls.index])
    assert general.force_rmse_N == pytest.approx(gen.mean(), rel=1e-12)
    assert "| rls_impedance |" in format_table(table)
    assert set(comparison.nominal_frames()) == {"rls_impedance", "general_impedance"}
    names = {p.name for p in tmp_path.joinpath("cmp").iterdir()}
    assert {"trials", "nominal", "runs.csv", "table.csv", "table.md", "comparison_force.png",
            "rls_vs_general.png"} <= names


def test_the_ablation_runs_each_controller_with_each_stop_on_the_same_cables():
    """Where the scenario measures the thickness, each controller runs with the depth stop and with the
    supervisor, which is told the σ the measurement is drawn with; both see the same cables."""
    from cosim.runner import structure_of
    from cosim.sweep import load_spec
    from cosim.wirestripper.study import comparison_specs

    trials, _ = comparison_specs(SCENARIOS / "full_operation.toml", n=2, controllers=["pid_force"], sigma=50e-6)
    assert set(trials["variants"]) == {"pid_force", "pid_force + supervisor"}
    assert trials["parameters"]["controller.insulation_thickness_measured"]["std"] == 50e-6
    for name, supervised in (("pid_force", 0.0), ("pid_force + supervisor", 1.0)):
        structure = structure_of(SCENARIOS / "full_operation.toml", trials["variants"][name])
        assert structure.start_value("controller.supervise") == supervised
        if supervised:
            assert structure.start_value("controller.thickness_uncertainty") == 50e-6
    runs = load_spec(trials).runs()
    by_point = {}
    for run in runs:
        by_point.setdefault(run.point, set()).add(run.parameters["cable.insulation_thickness"])
    assert len(runs) == 4 and all(len(values) == 1 for values in by_point.values())


def test_the_cable_population_is_the_documented_one():
    """The trials draw each cable parameter from its documented distribution, in order, from one
    seeded generator: the same numbers as drawing them by hand."""
    from cosim.sweep import load_spec
    from cosim.wirestripper.study import comparison_specs

    trials, _ = comparison_specs(SCENARIOS / "full_operation.toml", n=4, seed=7)
    points = load_spec(trials).points()
    rng = np.random.default_rng(7)
    for point in points:
        thickness = rng.uniform(2.5e-3, 3.4e-3)
        assert point["cable.insulation_thickness"] == thickness
        assert point["cable.E_insulation"] == rng.uniform(0.1e9, 0.4e9)
        assert point["cable.insulation_yield_stress"] == rng.uniform(8e6, 12e6)
        assert point["cable.insulation_fracture_energy"] == rng.uniform(1e3, 2e3)
        assert point["cable.unevenness_amplitude"] == rng.uniform(0.0, 0.1)
        # the standards' envelope: eccentricity to 0.9 t_n - 0.1 mm at 2.95 mm, conductor diameter +-1 %, 5 um sensor
        sigma = math.sqrt((0.1 * 2.95e-3 + 0.1e-3) ** 2 / 6 + (0.166e-3) ** 2 / 12 + (5e-6) ** 2)
        assert point["controller.insulation_thickness_measured"] == thickness + rng.normal(0.0, sigma)


def test_compare_keeps_the_scenarios_overrides_and_its_explicit_signals(tmp_path):
    """A comparison of a loaded scenario with overrides runs with them; a scenario that names its
    signals explicitly (one of them a variable only the RLS controller has) compares every controller,
    the others without that signal."""
    text = JUMP.read_text().replace('kind = "wire_stripper"', 'kind = "wire_stripper"\n'
                                    'signals = { force = "cable.f", stiffness_estimate = "controller.k_env_estimate" }')
    scenario = tmp_path / "explicit.toml"
    scenario.write_text(text)
    # (2 s: on the cable the RLS controller is back in contact by then, so the stiffness error is defined)
    comparison = compare(cosim.runner.structure_of(scenario, {"simulation.stop": 2.0}), n=1,
                         controllers=["rls_impedance", "pid_force"], executor="serial", folder=tmp_path / "c",
                         progress=False)
    assert set(comparison.runs.variant) == {"rls_impedance", "pid_force"} and (comparison.runs.status == "ok").all()
    frames = comparison.nominal_frames()
    assert frames["pid_force"].index[-1] == 2.0 and frames["rls_impedance"].index[-1] == 2.0
    runs = comparison.runs.set_index("variant")
    assert runs.loc["rls_impedance", "stiffness_error_pct"] >= 0  # the RLS runs have the signal
    assert np.isnan(runs.loc["pid_force", "stiffness_error_pct"])  # the PID runs go without it
    with pytest.raises(cosim.ScenarioError, match="from a file"):
        compare(JUMP.read_text(), n=1, executor="serial", folder=tmp_path / "d", progress=False)


def test_the_sigma_sweep_reports_each_variants_accuracy_with_its_interval(tmp_path):
    """One σ, one cable, one controller with both stops: a row per variant whose accuracy is the runs'
    own success, with the Wilson interval of 1 trial, and the table and figure written."""
    from cosim.sweep import open_sweep
    from cosim.wirestripper.study import accuracy_vs_sigma

    frame = accuracy_vs_sigma(SCENARIOS / "full_operation.toml", [50e-6], n=1, controllers=["pid_force"],
                              folder=tmp_path / "acc", executor="serial", progress=False)
    assert list(frame.variant) == ["pid_force", "pid_force + supervisor"] and (frame.sigma_um == 50).all()
    summary = open_sweep(tmp_path / "acc" / "sigma_50um").summary.set_index("variant")
    for _, row in frame.iterrows():
        success = summary.loc[row.variant, "success"]
        assert row.accuracy_pct == 100 * success
        assert (row.ci95_low_pct, row.ci95_high_pct) == pytest.approx(
            tuple(100 * v for v in wilson_interval(int(success), 1)))
    assert (tmp_path / "acc" / "accuracy_vs_sigma.png").is_file()
    assert "| pid_force + supervisor |" in (tmp_path / "acc" / "accuracy_vs_sigma.md").read_text()
