"""Each controller's law, sample by sample, against an independent computation of what it should
output: the blocks are driven directly with chosen measurements (no plant), and the expected voltage
is computed here from the law's equations with independent pieces — scipy's grid interpolation for
the fuzzy rule bases, scipy's B-splines and numerical integration for the wavelet, numpy's least
squares for the RLS identification — so that a wrong sign, weight, table entry or update is seen."""

from __future__ import annotations

import math

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.interpolate import BSpline, RegularGridInterpolator

import cosim
from conftest import on_linear_spring
from cosim.blocks import BLOCKS
from cosim.wirestripper import baselines
from cosim.wirestripper.controllers import FORCE_CONTROL, ImpedanceController
from cosim.wirestripper.identification import ELASTIC, YIELD, EnvironmentIdentifier, ScalarRLS

DT = 1e-3
F_REF = 20.0
NODES = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])


class Driven:
    """A controller block driven by hand: inputs f, x, f_ref at each sample, the voltage back."""

    def __init__(self, name: str, **parameters):
        self.block = BLOCKS[name]("controller")
        self.out = np.zeros(1)
        self.block.bind(["f", "x", "f_ref"], ["u"], self.out, [], np.zeros(0))
        self.block.initialize(0.0, 100.0, parameters)
        self.time = 0.0

    def sample(self, f: float, x: float = 1.0e-3, f_ref: float = F_REF) -> float:
        self.time += DT
        self.block.input_values[:] = (f, x, f_ref)
        self.block.evaluate(self.time)
        return float(self.out[0])

    def value(self, name: str) -> float:
        return float(self.block.values[self.block.index[name]])


# a force trace that crosses contact, rises past the reference and comes back: both error signs,
# growing and shrinking, up to the fuzzy sets' saturation
FORCES = [0.0, 0.2, 3.0, 8.0, 14.0, 19.0, 23.0, 27.0, 31.0, 28.0, 22.0, 18.0, 16.0, 17.5, 19.5, 20.5, 20.2, 19.9]


def filtered_rates(errors, tau=2e-3):
    """The baselines' error rate: a first-order filtered difference quotient, 0 at the first sample."""
    alpha = 1.0 - math.exp(-DT / tau)
    rates, rate = [0.0], 0.0
    for previous, error in zip(errors, errors[1:]):
        rate += alpha * ((error - previous) / DT - rate)
        rates.append(rate)
    return rates


def pid_like(errors, rates, gains, u_limit=12.0, stall_force_per_volt=115.6):
    """u = Kp e + I + Ki e dt + Kd ė, clamped, with I preloaded at contact with f_r / stall force per
    volt and integrating Ki e dt unless the output saturates in the error's direction; `gains` gives
    (Kp, Ki, Kd) for each sample."""
    integral = F_REF / stall_force_per_volt
    voltages = []
    for e, de, (kp, ki, kd) in zip(errors, rates, gains):
        unclamped = kp * e + integral + ki * e * DT + kd * de
        u = min(max(unclamped, -u_limit), u_limit)
        if u == unclamped or (unclamped > 0) != (e > 0):
            integral += ki * e * DT
        voltages.append(u)
    return voltages


def run_contact(name: str, **parameters):
    """Drive a baseline over FORCES; returns the voltages from first contact on and the errors."""
    driven = Driven(name, **parameters)
    voltages = [driven.sample(f) for f in FORCES]
    first = next(k for k, f in enumerate(FORCES) if f > 0.5)  # the contact_force default
    return driven, voltages[first:], [F_REF - f for f in FORCES[first:]]


def test_pid_force_law():
    driven, voltages, errors = run_contact("pid_force")
    kp, ki, kd = (driven.value(n) for n in ("kp", "ki", "kd"))
    expected = pid_like(errors, filtered_rates(errors), [(kp, ki, kd)] * len(errors))
    assert voltages == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert voltages[0] > 0 > voltages[errors.index(min(errors))]  # push below f_r, back off above it


def fuzzy_factor(table, e_n, de_n):
    """A rule base's gain factor: bilinear interpolation of its 5 x 5 singletons over the triangular
    sets' peaks, inputs saturated at ±1 (what weighted-average defuzzification of a triangular
    partition of unity with product inference is)."""
    grid = RegularGridInterpolator((NODES, NODES), np.array(table, dtype=float), method="linear")
    return float(grid([[min(max(e_n, -1.0), 1.0), min(max(de_n, -1.0), 1.0)]])[0])


def test_fuzzy_pid_law():
    driven, voltages, errors = run_contact("fuzzy_pid")
    kp, ki, kd, e_scale, rate_scale = (driven.value(n) for n in ("kp", "ki", "kd", "error_scale", "rate_scale"))
    rates = filtered_rates(errors)
    gains = [(kp * fuzzy_factor(baselines._FUZZY_KP, e / e_scale, de / rate_scale),
              ki * fuzzy_factor(baselines._FUZZY_KI, e / e_scale, de / rate_scale),
              kd * fuzzy_factor(baselines._FUZZY_KD, e / e_scale, de / rate_scale)) for e, de in zip(errors, rates)]
    expected = pid_like(errors, rates, gains)
    assert voltages == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert driven.value("kp_adapted") == pytest.approx(gains[-1][0], rel=1e-12)


def test_fuzzy_rule_bases_follow_their_rationale():
    """The rule bases' stated design (baselines.py): point symmetry in (e, ė) -> (−e, −ė), nominal
    gains at the set point with no rate, Kp larger while the error grows than while it closes, Ki
    largest at the set point and small at large errors, Kd largest near the set point with a fast rate."""
    kp, ki, kd = (np.array(t) for t in (baselines._FUZZY_KP, baselines._FUZZY_KI, baselines._FUZZY_KD))
    for table in (kp, ki, kd):
        assert np.array_equal(table, table[::-1, ::-1])
    assert kp[2, 2] == 1.0 and kd[2, 2] == 1.0
    assert kp[4, 4] > kp[4, 0] and kp[0, 0] > kp[0, 4]  # growing error: more gain than a closing one
    assert ki[2, 2] == ki.max() and ki[0, 0] == ki.min() and ki[4, 2] < ki[2, 2]
    assert kd[2, 0] == kd.max() and kd[0, 0] < kd[2, 0]


def test_triangular_sets_are_a_partition_of_unity():
    for z in np.linspace(-1.3, 1.3, 27):
        i, w = baselines._triangular_pair(z)
        membership = np.maximum(0.0, 1.0 - np.abs(min(max(z, -1.0), 1.0) - NODES) / 0.5)
        assert membership.sum() == pytest.approx(1.0)
        assert membership[i] == pytest.approx(1.0 - w, abs=1e-12) and membership[i + 1] == pytest.approx(w, abs=1e-12)


@pytest.mark.parametrize("boundary_layer", [1.0, 2.5])
def test_log_sliding_mode_law(boundary_layer):
    driven, voltages, errors = run_contact("log_sliding_mode", boundary_layer=boundary_layer)
    p = {n: driven.value(n) for n in ("lam", "boundary_layer", "gain_initial", "gain_min", "gain_max", "gain_rate",
                                       "gain_leak", "k_nominal", "speed_per_volt", "stall_force_per_volt")}
    integral, gain, expected = 0.0, p["gain_initial"], []
    for e in errors:  # f_ref constant: no feed-forward of its rate
        s = e + p["lam"] * (integral + e * DT)
        u_eq = F_REF / p["stall_force_per_volt"] + p["lam"] * e / (p["k_nominal"] * p["speed_per_volt"])
        phi = p["boundary_layer"]
        u_unclamped = u_eq + gain * float(np.clip(s / phi, -1.0, 1.0)) * math.log(1 + abs(s) / phi)
        u = min(max(u_unclamped, -12.0), 12.0)
        if u == u_unclamped or (u_unclamped > 0) != (s > 0):
            integral += e * DT
        if abs(s) > phi:
            gain += p["gain_rate"] * (abs(s) / phi - 1.0) * DT
        else:
            gain -= p["gain_leak"] * (gain - p["gain_min"]) * DT
        gain = min(max(gain, p["gain_min"]), p["gain_max"])
        expected.append(u)
    assert voltages == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert driven.value("switching_gain") == pytest.approx(gain, rel=1e-12)


def network_expected(driven, errors, basis):
    """PI + Ŵᵀφ(z) with the σ-modified gradient law, for a tensor-product basis φ = b(z_e) b(z_ė)ᵀ."""
    p = {n: driven.value(n) for n in ("kp", "ki", "error_scale", "rate_scale", "surface_rate_weight", "leakage",
                                       "weight_limit", "adaptation_gain", "stall_force_per_volt")}
    rates = filtered_rates(errors)
    integral = F_REF / p["stall_force_per_volt"]
    weights, voltages = None, []
    for e, de in zip(errors, rates):
        phi = np.outer(basis(np.clip(e / p["error_scale"], -1, 1)), basis(np.clip(de / p["rate_scale"], -1, 1)))
        weights = np.zeros_like(phi) if weights is None else weights
        u_nn = float(np.sum(weights * phi))
        u_unclamped = p["kp"] * e + integral + p["ki"] * e * DT + u_nn
        u = min(max(u_unclamped, -12.0), 12.0)
        if u == u_unclamped or (u_unclamped > 0) != (e > 0):
            integral += p["ki"] * e * DT
        s = (e + p["surface_rate_weight"] * de) / p["error_scale"]
        if u == u_unclamped or (u_unclamped > 0) != (s > 0):
            g = p["adaptation_gain"] * DT
            weights = np.clip(weights * (1 - g * p["leakage"]) + g * s * phi, -p["weight_limit"], p["weight_limit"])
        voltages.append(u)
    return voltages, weights


def test_rbf_adaptive_law():
    driven, voltages, errors = run_contact("rbf_adaptive")
    width = driven.value("rbf_width")
    expected, weights = network_expected(driven, errors, lambda z: np.exp(-(z - NODES) ** 2 / (2 * width ** 2)))
    assert voltages == pytest.approx(expected, rel=1e-10, abs=1e-12)
    assert driven.value("weight_norm") == pytest.approx(np.linalg.norm(weights), rel=1e-10)
    assert driven.value("weight_norm") > 0  # it learned


# ---- the cubic B-spline wavelet of Chui and Wang ---------------------------------------------------


def cardinal_bspline(order: int):
    """N_m on [0, m] from scipy (an implementation independent of baselines._bspline)."""
    return BSpline.basis_element(np.arange(order + 1.0), extrapolate=False)


def chui_wang(x):
    """ψ_4 from its two-scale relation with scipy's B-splines: Σ q_n N_4(2x − n)."""
    n8, n4 = cardinal_bspline(8), cardinal_bspline(4)
    q = [(-1) ** n / 8.0 * sum(math.comb(4, l) * np.nan_to_num(n8(n - l + 1.0)) for l in range(5)) for n in range(11)]
    return sum(qn * np.nan_to_num(n4(2.0 * np.asarray(x, dtype=float) - n)) for n, qn in enumerate(q))


def test_cardinal_bspline_matches_scipy():
    for order in (1, 2, 4, 8):
        xs = np.linspace(-0.5, order + 0.5, 97) + 1e-3  # off the knots (scipy closes the last interval)
        ours = np.array([baselines._bspline(order, x) for x in xs])
        assert ours == pytest.approx(np.nan_to_num(cardinal_bspline(order)(xs)), abs=1e-12)


def test_wavelet_table_is_the_chui_wang_wavelet():
    table, per_unit = baselines.chui_wang_wavelet_table()
    xs = np.arange(len(table)) / per_unit
    reference = chui_wang(xs)
    assert table == pytest.approx(reference / np.max(np.abs(reference)), abs=1e-12)
    # what makes it that wavelet: support [0, 7], symmetric about 3.5, four vanishing moments, and
    # orthogonal to every shift of the scaling function N_4 (semi-orthogonality)
    assert table[0] == pytest.approx(0.0, abs=1e-12) and table[-1] == pytest.approx(0.0, abs=1e-12)
    assert table == pytest.approx(table[::-1], abs=1e-12)
    norm = quad(lambda x: chui_wang(x) ** 2, 0, 7, limit=200, points=np.arange(0.5, 7, 0.5))[0]
    for k in range(4):
        moment = quad(lambda x: x ** k * chui_wang(x), 0, 7, limit=200, points=np.arange(0.5, 7, 0.5))[0]
        assert abs(moment) < 1e-9 * 3.5 ** k * math.sqrt(norm)
    n4 = cardinal_bspline(4)
    for shift in range(-3, 7):
        inner = quad(lambda x: chui_wang(x) * np.nan_to_num(n4(x - shift)), 0, 7, limit=200,
                     points=np.arange(0.5, 7, 0.5))[0]
        assert abs(inner) < 1e-9


def test_wavelet_network_basis():
    """The per-axis basis: the scaling node N_4(a z + 2)/N_4(2), the level-0 wavelets ψ(a z − k) and
    the level-1 wavelets ψ(2 a z − k), ψ(x) = ψ_4(x + 3.5) normalised to a peak of 1."""
    driven = Driven("bspline_wavelet_adaptive")
    block = driven.block
    a = driven.value("wavelet_dilation")
    peak = np.max(np.abs(chui_wang(np.linspace(0, 7, 7001))))
    psi = lambda x: chui_wang(x + 3.5) / peak  # noqa: E731
    n4 = cardinal_bspline(4)
    out = np.zeros(block.basis_size)
    for z in np.linspace(-1, 1, 41):
        block.basis_axis(z, out)
        expected = [float(np.nan_to_num(n4(a * z + 2.0))) / float(n4(2.0))]
        expected += [float(psi(a * z - k)) for k in range(-2, 3)] + [float(psi(2 * a * z - k)) for k in range(-4, 5)]
        assert out == pytest.approx(expected, abs=2e-5)  # the table is interpolated linearly at 200 points per unit


def test_bspline_wavelet_adaptive_law():
    driven, voltages, errors = run_contact("bspline_wavelet_adaptive")
    block = driven.block
    buffer = np.zeros(block.basis_size)

    def basis(z):
        block.basis_axis(float(z), buffer)
        return buffer.copy()

    expected, weights = network_expected(driven, errors, basis)
    assert voltages == pytest.approx(expected, rel=1e-10, abs=1e-12)
    assert driven.value("weight_norm") == pytest.approx(np.linalg.norm(weights), rel=1e-10) and weights.any()


# ---- the impedance controllers ---------------------------------------------------------------------


@pytest.mark.parametrize("lam", [1.0, 0.97])
def test_scalar_rls_is_weighted_least_squares(lam):
    """With a vast P0, recursive least squares with forgetting λ is the least-squares fit of all
    samples weighted λ^(n−i) (numpy's lstsq on the weighted rows)."""
    rng = np.random.default_rng(5)
    phi = rng.uniform(0.5e-6, 8e-6, 60)  # blade advances [m]
    y = 6.2e5 * phi + rng.normal(0.0, 0.3, len(phi))  # force increments [N]
    estimate = ScalarRLS(0.0, 1e18)
    for p, yi in zip(phi, y):
        estimate.update(float(yi), float(p), lam)
    weights = np.sqrt(lam ** np.arange(len(phi))[::-1])
    (k,), *_ = np.linalg.lstsq((weights * phi)[:, None], weights * y, rcond=None)
    assert estimate.theta == pytest.approx(k, rel=1e-6)


def jenkin_environment(positions, k=8e5, rest=1.0e-3, threshold=20.0):
    """The spring-with-threshold environment written out: f = k (x − x_e) ≥ 0, and where that exceeds
    the threshold the rest position moves to x − threshold/k (never back). Returns forces, rests."""
    forces, rests = [], []
    for x in positions:
        f = k * (x - rest)
        if f > threshold:
            rest, f = x - threshold / k, threshold
        forces.append(max(f, 0.0))
        rests.append(rest)
    return np.array(forces), np.array(rests)


def test_the_identifier_finds_stiffness_rest_position_and_threshold_of_a_cutting_environment():
    """Load elastically, cut 0.5 mm at the threshold, unload 10 um and reload: the identifier keeps
    k̂ at the spring's stiffness through the cut (a pure-spring regressor would drag it to zero),
    identifies the threshold, moves x̂_e with the groove, and classifies the periods."""
    k, threshold = 8e5, 20.0
    path = np.concatenate([1.0e-3 + np.linspace(2e-6, 24e-6, 12),  # elastic loading to 19.2 N
                           1.024e-3 + np.linspace(4e-6, 500e-6, 125),  # the cut
                           1.524e-3 - np.linspace(1e-6, 10e-6, 10),  # unloading
                           1.514e-3 + np.linspace(1e-6, 9e-6, 9)])  # reloading, below the threshold
    forces, rests = jenkin_environment(path, k, 1.0e-3, threshold)
    identifier = EnvironmentIdentifier(7.7e5, 1.0e-3)
    regimes, models = [], []
    for x, f in zip(path, forces):
        regimes.append(identifier.update(float(x), float(f), 0.05))
        models.append((identifier.rest_position, identifier.stiffness, identifier.f_yield))
    # through the cut the rest position follows the groove by the flow rule, x − f̂_yield/k̂: the true
    # groove within k̂'s error then on the 25 um indentation (2 % low through the cut: the straddling
    # period's clipped share, undone by the unloading that follows)
    rest, stiffness, threshold = models[136]
    assert rest == pytest.approx(path[136] - threshold / stiffness, abs=1e-12)
    assert rest == pytest.approx(rests[136], abs=0.6e-6) and stiffness == pytest.approx(k, rel=0.025)
    # within 0.5 %: the one period straddling the onset of the cut moves k̂ by its clipped 3 sigma share
    assert identifier.stiffness == pytest.approx(k, rel=5e-3)
    assert identifier.f_yield == pytest.approx(threshold, rel=1e-3)  # (the straddling period again)
    assert identifier.rest_position == pytest.approx(rests[-1], abs=0.098e-6)  # within one encoder count
    assert identifier.rest_position > 1.0e-3 + 498e-6  # it moved with the cut
    # the first period far below the spring (the one that straddles the onset) waits (0), the next ones
    # confirm the cut
    assert regimes[:12] == [ELASTIC] * 12 and regimes[12] == 0
    assert regimes[13:137] == [YIELD] * 124 and set(regimes[137:]) == {ELASTIC}
    assert identifier.yield_updates == 124


def test_forgetting_follows_the_error_variance():
    """λ = 1 − r/N0 with r the running mean of e²/σ²: at the noise (r ≈ 1) λ stays near 0.999 under
    0.5 N of noise; a tenfold stiffness jump drops it to its floor within a few updates."""
    rng = np.random.default_rng(3)
    sigma = 0.5 / math.sqrt(5)  # the noise of a 5-sample mean of 0.5 N samples
    identifier = EnvironmentIdentifier(8e5, 1.0e-3)
    x = 1.0e-3 + 25e-6 + 2e-6 * np.sin(np.arange(2000) * 0.3)  # a blade dithering about 20 N
    lams = []
    for xi in x:
        identifier.update(float(xi), 8e5 * (xi - 1.0e-3) + float(rng.normal(0.0, sigma)), sigma)
        lams.append(identifier.lam)
    assert np.min(lams[100:]) >= 0.99 and np.mean(lams[100:]) > 0.998
    assert identifier.lam == pytest.approx(min(max(1 - identifier.normalised_error / 1000, 0.9), 0.9995), rel=1e-12)
    after = []
    for xi in x[:200]:
        identifier.update(float(xi), 8e6 * (xi - 1.0e-3) + float(rng.normal(0.0, sigma)), sigma)
        after.append(identifier.lam)
    # at once to the floor; the new stiffness and the memory back within 1 s (200 periods of 5 ms, those
    # of the unloading half-swings informing the stiffness)
    assert max(after[:3]) == identifier.forgetting_min
    assert identifier.stiffness == pytest.approx(8e6, rel=0.03)
    assert min(after[150:]) > 0.99


def test_impedance_filter_is_implicit_euler_of_its_equation():
    """m ë + b ė + k e = f_r − f integrated by implicit Euler, x_r = f_r/k̂ + x_e, and the command
    x_d = x_r + x_f handed to the position loop, for the general impedance controller (k̂, x_e fixed)."""
    driven = Driven("general_impedance")
    p = {n: driven.value(n) for n in ("m_impedance", "b_impedance", "k_impedance", "k_env_initial",
                                       "surface_position", "kp_position", "ki_position")}
    forces = [0.0, 1.0, 4.0, 9.0, 15.0, 21.0, 24.0, 22.0, 20.5]
    commands, x_fs, x = [], [], 0.0  # the blade starts at 0, where the command starts
    for f in forces:
        driven.sample(f, x)
        commands.append(driven.value("x_d"))
        x_fs.append(driven.value("x_f"))
        x = commands[-1]  # a servo that follows its command: the voltage never saturates, the filter runs
    assert max(abs(driven.block.loop.last_error), 0) < 1e-4
    first = next(k for k, f in enumerate(forces) if f > 0.5)
    x_r = F_REF / p["k_env_initial"] + p["surface_position"]
    # at contact the filter starts where the command is (continuity): x_f = x_d(before) − x_r, v_f = 0
    x_f, v_f = commands[first - 1] - x_r, 0.0
    m, b, k = p["m_impedance"], p["b_impedance"], p["k_impedance"]
    for j in range(first, len(forces)):
        drive = F_REF - forces[j]
        v_f = (m * v_f + DT * (drive - k * x_f)) / (m + DT * b + DT * DT * k)
        x_f += DT * v_f
        assert x_fs[j] == pytest.approx(x_f, rel=1e-12, abs=1e-18)
        assert commands[j] == pytest.approx(x_r + x_f, rel=1e-12)
    assert driven.value("x_r") == pytest.approx(x_r, rel=1e-15)


@pytest.mark.parametrize("block", ["rls_impedance", "pid_force"])
def test_first_contact_locates_the_surface(block):
    """At first contact the surface is where the blade is, less the indentation the contact force made
    on the assumed stiffness: x − f/k_env_initial, recorded once; on a linear spring of that stiffness
    behind the cable's surface (the UnilateralSpring test model) that is the surface — as the encoder
    sees it: off by the encoder's lead over the true blade (the nut's play, the axial chain's
    deflection), within one sample's travel."""
    scenario = on_linear_spring(Path("scenarios/constant_force_stiffness_jump.toml").read_text())
    result = cosim.run(scenario, {"components.controller.block": block, "simulation.stop": 1.0,
                                  "controller.k_env_initial": 5e4,  # the spring's: the premise of the law
                                  "record.variables": ["controller.*", "gear.x", "gear.x_encoder", "cable.*"]},
                       write_files=False)
    frame = result.frame
    phase = frame["controller.phase"].to_numpy()
    first = int(np.argmax(phase == FORCE_CONTROL))
    row = frame.iloc[first]
    k0 = 5e4
    assert row["controller.surface_at_contact"] == pytest.approx(row["controller.x"] - row["controller.f_measured"] / k0,
                                                                 rel=1e-15)
    assert np.isnan(frame["controller.surface_at_contact"].iloc[first - 1])
    assert (frame["controller.surface_at_contact"].iloc[first:] == row["controller.surface_at_contact"]).all()
    surface = result.structure.start_value("cable.surface")
    encoder_lead = row["gear.x_encoder"] - row["gear.x"]
    assert 20e-6 < encoder_lead < 30e-6  # the nut's 50 um play, taken up on its front flank, and the chain
    assert abs(row["controller.surface_at_contact"] - (surface + encoder_lead)) < 1e-6
    if block == "rls_impedance":  # the identified rest position starts there as well
        assert row["controller.surface_estimate"] == pytest.approx(row["controller.surface_at_contact"], rel=1e-15)


def test_general_impedance_ignores_identification_switches():
    driven = Driven("general_impedance", identify=1.0, schedule_gains=1.0)
    for f in FORCES:
        driven.sample(f, 1.0e-3 + f / 5e4)
    assert driven.value("k_env_estimate") == driven.value("k_env_initial")
    assert isinstance(driven.block, ImpedanceController) and driven.value("identify") == 0.0


def test_sensor_model_adds_the_seeded_noise_then_quantizes():
    """f_measured = q·round((f + σ z_k)/q), z_k the standard normals of numpy's generator seeded with
    noise_seed, one per sample in order."""
    sigma, q, seed = 0.5, 0.1, 7
    driven = Driven("pid_force", sensor_noise=sigma, quantization=q, noise_seed=float(seed))
    z = np.random.default_rng(seed).standard_normal(len(FORCES) + 1)[1:]  # the first: the sample at t0
    measured = []
    for f in FORCES:
        driven.sample(f)
        measured.append(driven.value("f_measured"))
    expected = q * np.floor((np.array(FORCES) + sigma * z) / q + 0.5)
    assert measured == pytest.approx(expected.tolist(), abs=1e-12)


def spring_samples(driven, forces, k=8e5, rest=1.0e-3):
    """Drive the controller with the forces of a spring: the blade where the spring carries them."""
    for f in forces:
        driven.sample(f, rest + f / k)


def test_the_stop_rule_fires_when_the_mean_force_meets_the_reference_and_resumes_on_a_change():
    """Paper §3.3: identification stops once the mean force over stop_window is within
    stop_tolerance·f_r of f_r while the model explains the data (r ≤ stop_convergence); it resumes
    when the mean over restart_window leaves f_r by restart_tolerance·f_r."""
    driven = Driven("rls_impedance", identification_period=DT, stop_window=10 * DT, restart_window=5 * DT)
    spring_samples(driven, [0.0] + list(np.linspace(3.0, 19.0, 17)))  # contact, the force rising
    # (within 0.5 %: the 7.7e5 N/m prior weighs like a sample)
    assert driven.value("identifying") == 1.0 and driven.value("k_env_estimate") == pytest.approx(8e5, rel=5e-3)
    spring_samples(driven, [F_REF + 0.5, F_REF - 0.5] * 5)  # a mean at f_r, but a window that began off it
    spring_samples(driven, [F_REF + 0.015, F_REF - 0.005] * 5)  # the mean within 0.001 f_r = 0.02 N
    assert driven.value("identifying") == 0.0
    estimate = driven.value("k_env_estimate")
    spring_samples(driven, [F_REF * 1.04] * 5)  # 4 % off: within the restart tolerance (5 %)
    assert driven.value("identifying") == 0.0 and driven.value("k_env_estimate") == estimate
    spring_samples(driven, [F_REF * 1.06] * 5)
    assert driven.value("identifying") == 1.0


def test_the_stop_rule_waits_for_the_model_to_explain_the_data():
    """A mean force at f_r is not enough while the prediction errors are far above the noise."""
    driven = Driven("rls_impedance", identification_period=DT, stop_window=10 * DT)
    spring_samples(driven, [0.0] + list(np.linspace(3.0, 19.0, 17)))
    for f in [F_REF] * 10:  # at f_r, but the blade 20 um off where the identified spring puts it
        driven.sample(f, 1.0e-3 + f / 8e5 + 20e-6)
    assert driven.value("normalised_error") > 3.0 and driven.value("identifying") == 1.0


def test_pid_with_an_unfiltered_rate():
    """rate_filter_tau = 0: ė is the plain difference quotient."""
    driven, voltages, errors = run_contact("pid_force", rate_filter_tau=0.0, kd=1e-3)
    rates = [0.0] + [(b - a) / DT for a, b in zip(errors, errors[1:])]
    expected = pid_like(errors, rates, [(driven.value("kp"), driven.value("ki"), 1e-3)] * len(errors))
    assert voltages == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_the_stiffness_updates_only_with_excitation():
    """A blade at rest carries no information about the slope: k̂ changes only once the blade moved
    min_step between periods, whatever the force does meanwhile."""
    identifier = EnvironmentIdentifier(8e5, 1.0e-3)
    x = 1.0e-3 + 10e-6
    identifier.update(x, 8.0, 0.05)
    for f in (8.5, 9.0, 9.5):  # the force changes, the blade moves 0.4 um at most: no update
        x += 0.1e-6
        identifier.update(x, f, 0.05)
        assert identifier.stiffness == 8e5
    identifier.update(x + 0.6e-6, 10.0, 0.05)
    assert identifier.stiffness != 8e5


def test_the_impedance_filter_holds_while_the_voltage_saturates_its_way():
    """The guard of docs/design.md: while the position loop's voltage is at its limit in the direction the
    filter's correction moves, the filter does not integrate (no wind-up through the filter); once
    the loop leaves the limit it integrates again."""
    driven = Driven("general_impedance")
    driven.sample(0.0, -1e-3)  # the blade 1 mm behind its command: the loop saturates, pushing
    driven.sample(2.0, -1e-3)  # contact: the filter starts and its correction moves inward (f < f_r)
    assert driven.block.loop.saturated and driven.block.v_f > 0 and driven.block.loop.last_error > 0
    held = driven.value("x_f")
    driven.sample(2.0, -1e-3)
    assert driven.value("x_f") == held
    driven.sample(2.0, driven.value("x_d"))  # the blade at its command: no saturation, the filter moves
    driven.sample(2.0, driven.value("x_d"))
    assert not driven.block.loop.saturated and driven.value("x_f") != held


def test_rls_ignores_a_force_at_its_threshold():
    """RLS updates only while the period-mean force exceeds rls_min_force: a quantized force of
    exactly the threshold (2.0 N with a 0.1 N resolution) leaves the estimate alone."""
    driven = Driven("rls_impedance", quantization=0.1, identification_period=DT)
    driven.sample(0.0, 1.0e-3)
    driven.sample(1.0, 1.0e-3 + 1.0 / 8e5)  # contact below the threshold: no update
    estimate = driven.value("k_env_estimate")
    driven.sample(2.0, 1.0e-3 + 2.0 / 8e5)  # at the threshold: still none
    assert driven.value("f_measured") == 2.0 and driven.value("k_env_estimate") == estimate
    driven.sample(2.1, 1.0e-3 + 2.1 / 8e5)  # above it: an update of the rest position
    driven.sample(3.0, 1.0e-3 + 3.0 / 8e5)  # and, the blade having moved, of the stiffness
    assert driven.value("k_env_estimate") != estimate


def test_eq10_with_the_identified_environment_sample_by_sample():
    """The RLS controller on a spring, its servo following the command exactly: every sample,
    x_r = f_r/k̂ + x̂_e with the published estimates (Eq. 10), x_d = x_r + x_f, and x_f the implicit
    Euler step of the scheduled impedance filter after the bumpless shift — when an estimate changes,
    x_f moves by the opposite of the step it made in x_r (here no flow: the spring never yields)."""
    from conftest import hand_set

    gains = {key.split(".", 1)[1]: value for key, value in hand_set("rls_impedance").items()}
    driven = Driven("rls_impedance", identification_period=DT, **gains)
    k_spring, rest = 8e5, 20e-6  # the command starts at the blade's 0: 10 samples of approach at 2 mm/s
    p = {n: driven.value(n) for n in ("m_impedance", "b_impedance", "k_impedance", "k_env_initial", "k_env_min",
                                       "k_env_max")}
    x = 0.0
    rows = []
    for _ in range(400):
        driven.sample(max(k_spring * (x - rest), 0.0), x)
        rows.append({n: driven.value(n) for n in ("phase", "k_env_estimate", "surface_estimate", "x_r", "x_f", "x_d",
                                                   "f_measured")})
        rows[-1]["saturated"] = bool(getattr(driven.block.loop, "saturated", False))
        rows[-1]["loop_error"] = driven.block.loop.last_error
        x = rows[-1]["x_d"]  # the servo follows
    force_control = [r for r in rows if r["phase"] == FORCE_CONTROL]
    assert len(force_control) > 300
    changes = 0
    # the contact sample: the filter starts where the command was (x_f = x_d before − x_r), at rest, and steps once
    before = rows[rows.index(force_control[0]) - 1]
    v_f = (force_control[0]["x_f"] - (before["x_d"] - force_control[0]["x_r"])) / DT
    for previous, row in zip(force_control, force_control[1:]):
        k_env = min(max(row["k_env_estimate"], p["k_env_min"]), p["k_env_max"])
        k_before = min(max(previous["k_env_estimate"], p["k_env_min"]), p["k_env_max"])
        assert row["x_r"] == pytest.approx(F_REF / k_env + row["surface_estimate"], rel=1e-15, abs=1e-18)
        assert row["x_d"] == pytest.approx(row["x_r"] + row["x_f"], rel=1e-15, abs=1e-18)
        shift = F_REF / k_env - F_REF / k_before + row["surface_estimate"] - previous["surface_estimate"]
        changes += shift != 0.0
        scale = k_env / p["k_env_initial"]
        m, b, k = scale * p["m_impedance"], scale * p["b_impedance"], scale * p["k_impedance"]
        x_f = previous["x_f"] - shift
        held = previous["saturated"] and (v_f > 0) == (previous["loop_error"] > 0)  # the anti-wind-up guard
        if not held:
            v_f = (m * v_f + DT * (F_REF - row["f_measured"] - k * x_f)) / (m + DT * b + DT * DT * k)
            x_f += DT * v_f
        assert row["x_f"] == pytest.approx(x_f, rel=1e-9, abs=1e-15)
    assert changes > 10  # the estimates moved, and the shifts were checked
    assert force_control[-1]["k_env_estimate"] == pytest.approx(k_spring, rel=0.01)
    assert abs(force_control[-1]["f_measured"] - F_REF) < 0.05 * F_REF
