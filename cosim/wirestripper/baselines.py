"""Baseline force controllers of the paper's Table 2 (docs/design.md "Controller"), as Python blocks.

Every baseline subclasses :class:`cosim.wirestripper.controllers.ForceController`, which supplies the sensor model
(seeded noise, quantization, filter), the sample period, the phases (approach, force control, hold,
retract), the depth stop and the voltage limit; a baseline only writes the force law
``u = force_law(f)`` used in the force-control phase. The sign convention is docs/design.md's: x positive
into the cable, f >= 0 compressive, the force error e = f_r − f (e > 0: push harder, u > 0).

| block | law | what adapts online |
|---|---|---|
| ``pid_force`` | u = Kp e + Ki ∫e + Kd ė_f | the integral (learned bias voltage); fixed gains |
| ``fuzzy_pid`` | the PID with Kp, Ki, Kd scaled every sample by a 5×5 fuzzy rule base on (e, ė) | Kp, Ki, Kd |
| ``rbf_adaptive`` | PI + Gaussian RBF network Ŵᵀh(e, ė), σ-modified gradient law | the RBF weights Ŵ |
| ``bspline_wavelet_adaptive`` | PI + cubic B-spline (Chui–Wang) wavelet network Ŵᵀψ(e, ė) | the wavelet weights Ŵ |
| ``log_sliding_mode`` | s = e + λ∫e, u = u_eq + K sat(s/φ) ln(1 + abs(s)/φ) | the switching gain K |

None loads pretrained weights: networks start from zero weights, adapted gains from their nominal
values. Defaults are tuned (by hand, docs/design.md's rule: only the controller's own parameters, the
plant stays fixed) on ``scenarios/constant_force_stiffness_jump.toml`` and checked on the sine, ramp
and full-operation scenarios. The design model, shared by all of them (the drive as a heavily damped
velocity actuator, ServoMotor + GearTrain defaults): blade speed ẋ ≈ b_v u − f/d with
b_v = 1.36e-3 m/(s·V) and d = 85000 N·s/m, a 4.9 ms mechanical lag; on an environment of stiffness k
the force obeys ḟ ≈ k (b_v u − f/d), an integrator of gain k·b_v = 68 N/(V·s) on the 5e4 N/m insulation
and ten times that after the stiffness jump. A linear force loop with proportional gain Kp [V/N] thus
crosses over near k·b_v·Kp: Kp ≈ 0.15 V/N puts it near 10 rad/s on the insulation and 100 rad/s at ten
times the stiffness, where the lag and the sample delay still leave ~50° of phase margin. That
tenfold range of loop gain is what every fixed default here has to survive; none schedules its gains on
an identified stiffness (that is the RLS-impedance controller's advantage).
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import clamp, local, parameter, register_block
from .controllers import ForceController

# shared by every baseline (appended to each one's VARIABLES)
_SHARED = [
    parameter("rate_filter_tau", 2e-3, "s", "time constant of the first-order filter on the force-error rate ė "
              "(a 2 ms filter: below the 4.9 ms mechanical lag, so it costs little phase at the ~100 rad/s "
              "crossover, and it tames the derivative of a quantized or noisy force)", min=0.0),
    parameter("stall_force_per_volt", 115.6, "N/V", "drive model: blade force per volt at standstill, "
              "b_v·d = 1.36e-3 m/(s·V) × 85000 N·s/m (ServoMotor + GearTrain defaults); preloads the "
              "integrator at contact and gives the equivalent control", min=0.0),
    local("error", "N", "force error e = f_r − f_measured"),
    local("error_rate", "N/s", "filtered force-error rate ė"),
]


class BaselineController(ForceController):
    """Shared pieces of the baselines: the force error and its filtered rate, the PI integrator
    with conditional-integration anti-windup, preloaded at contact with the stall voltage of f_r."""

    def start(self, time):
        super().start(time)
        self._reset_force_law()

    def on_contact(self, time, force):
        self._reset_force_law()
        v = self.values
        gain = v[self.i_stall_force_per_volt]
        # preload: the voltage that holds f_r at standstill, as integral state (u_i = Ki·∫e)
        self.u_integral = v[self.i_f_ref] / gain if gain > 0 else 0.0

    def _reset_force_law(self):
        self.last_error = None
        self.rate = 0.0
        self.u_integral = 0.0  # integral term in volts (Ki·∫e accumulated), so Ki may change online

    def error_and_rate(self, dt: float, force: float) -> tuple[float, float]:
        """e = f_r − f and its first-order filtered difference quotient ė (0 at the first sample)."""
        v = self.values
        error = v[self.i_f_ref] - force
        if self.last_error is not None and dt > 0:
            raw = (error - self.last_error) / dt
            tau = v[self.i_rate_filter_tau]
            alpha = 1.0 - math.exp(-dt / tau) if tau > 0 else 1.0
            self.rate += alpha * (raw - self.rate)
        self.last_error = error
        v[self.i_error] = error
        v[self.i_error_rate] = self.rate
        return error, self.rate

    def saturate(self, u_unclamped: float, error: float, ki: float, dt: float) -> float:
        """Clamp to ±u_limit and integrate Ki·e unless the output saturates in the error's direction
        (conditional integration: the integral cannot wind up against the voltage limit)."""
        limit = self.values[self.i_u_limit]
        u = clamp(u_unclamped, limit)
        if u == u_unclamped or (u_unclamped > 0) != (error > 0):
            self.u_integral += ki * error * dt
        return u


# -- 1. PID -------------------------------------------------------------------------------------------


@register_block("pid_force")
class PIDForce(BaselineController):
    """PID force control (paper Table 2, PID-WSMA): u = Kp e + Ki ∫e dt + Kd ė_f, e = f_r − f,
    clamped to ±u_limit with conditional-integration anti-windup; the integrator is preloaded at
    contact with f_r / stall_force_per_volt. The gains are fixed; the integral (``integral_voltage``)
    is the one quantity learned online — the bias voltage the drive needs to hold f_r."""

    VARIABLES = [
        parameter("kp", 0.2, "V/N", "proportional gain: crossover ~14 rad/s on the 5e4 N/m insulation and "
                  "~140 rad/s after the tenfold stiffness jump (module docstring); tuned on the constant-force "
                  "scenario (0.15 recovers slower, the same stability)", min=0.0),
        parameter("ki", 1.2, "V/(N.s)", "integral gain: PI zero at Ki/Kp = 6 rad/s, below the crossover on "
                  "the insulation (removes the error the drive's force leak d leaves); tuned as kp", min=0.0),
        parameter("kd", 5e-5, "V.s/N", "derivative gain: a lead zero at Kp/Kd = 4000 rad/s, i.e. barely any: "
                  "more (2e-4) slowed the recovery after the stiffness jump in the tuning runs", min=0.0),
        *_SHARED,
        local("integral_voltage", "V", "integral term Ki ∫e (learned online)"),
    ]

    def force_law(self, time, dt, force):
        v = self.values
        e, de = self.error_and_rate(dt, force)
        ki = v[self.i_ki]
        u = self.saturate(v[self.i_kp] * e + self.u_integral + ki * e * dt + v[self.i_kd] * de, e, ki, dt)
        v[self.i_integral_voltage] = self.u_integral
        return u


# -- 2. fuzzy PID ------------------------------------------------------------------------------------

# 5 triangular sets NB NS ZE PS PB on the normalised input [-1, 1] (peaks at -1, -0.5, 0, 0.5, 1;
# saturated beyond ±1). Rows: e, columns: ė. Consequents are singletons (gain factors); the
# weighted-average (centroid of singletons) defuzzification of a triangular partition of unity is
# the bilinear interpolation of these tables between the four active rules.
# Rationale (e = f_r − f; e and ė of the same sign: the error grows; opposite signs: it shrinks):
#   Kp: larger while the error grows or is large, smaller while a large error closes fast (brake)
#       and around the set point with a fast rate (damps a ringing loop, e.g. on a stiffer cable);
#   Ki: small at large errors (no integral overshoot), large near the set point (removes the
#       remaining error quickly);
#   Kd: large near the set point with a fast rate (damping), small at a large error (no kick).
_FUZZY_KP = (
    (1.4, 1.3, 1.2, 0.9, 0.7),  # e NB (force far above f_r)
    (1.2, 1.1, 1.0, 0.8, 0.7),  # e NS
    (0.8, 0.9, 1.0, 0.9, 0.8),  # e ZE
    (0.7, 0.8, 1.0, 1.1, 1.2),  # e PS
    (0.7, 0.9, 1.2, 1.3, 1.4),  # e PB (force far below f_r)
)
_FUZZY_KI = (
    (0.2, 0.3, 0.4, 0.3, 0.2),
    (0.5, 0.8, 1.0, 0.8, 0.5),
    (0.8, 1.2, 1.6, 1.2, 0.8),
    (0.5, 0.8, 1.0, 0.8, 0.5),
    (0.2, 0.3, 0.4, 0.3, 0.2),
)
_FUZZY_KD = (
    (0.5, 0.6, 0.5, 0.6, 0.5),
    (1.2, 1.0, 0.8, 1.0, 1.2),
    (1.6, 1.2, 1.0, 1.2, 1.6),
    (1.2, 1.0, 0.8, 1.0, 1.2),
    (0.5, 0.6, 0.5, 0.6, 0.5),
)


def _triangular_pair(z: float) -> tuple[int, float]:
    """Active sets of a 5-set triangular partition on [-1, 1]: returns (i, w) so that set i has
    membership 1 − w and set i + 1 membership w (inputs saturate at ±1)."""
    position = (clamp(z, 1.0) + 1.0) * 2.0  # 0 .. 4
    i = min(int(position), 3)
    return i, position - i


def _fuzzy(table, i: int, wi: float, j: int, wj: float) -> float:
    """Weighted-average defuzzification of the four active rules (product inference)."""
    r0, r1 = table[i], table[i + 1]
    return ((1 - wi) * ((1 - wj) * r0[j] + wj * r0[j + 1]) + wi * ((1 - wj) * r1[j] + wj * r1[j + 1]))


@register_block("fuzzy_pid")
class FuzzyPID(BaselineController):
    """Fuzzy self-tuning PID (paper Table 2, F-WSMA): the PID of :class:`PIDForce` whose gains are
    set every sample to Kp = kp·F_p(e_n, ė_n), Ki = ki·F_i, Kd = kd·F_d, with e_n = e/error_scale and
    ė_n = ė/rate_scale, F the 5×5 rule bases above (triangular sets NB..PB, product inference,
    weighted-average defuzzification). Adapts: Kp, Ki, Kd (locals ``kp_adapted`` etc.)."""

    VARIABLES = [
        parameter("kp", 0.15, "V/N", "nominal proportional gain (below the PID's, so that the largest fuzzy "
                  "factor 1.4 stays inside the PID's stable range at ten times the stiffness)", min=0.0),
        parameter("ki", 1.0, "V/(N.s)", "nominal integral gain (the PID's order; tuned on the constant-force "
                  "scenario, 0.5 and 1.5 were slower)", min=0.0),
        parameter("kd", 2e-4, "V.s/N", "nominal derivative gain (the PID's)", min=0.0),
        parameter("error_scale", 10.0, "N", "force error mapped to ±1 (PB/NB): half the 20 N reference of the "
                  "paper's tracking tests", min=1e-9),
        parameter("rate_scale", 500.0, "N/s", "error rate mapped to ±1: the rate of a 10 N error closing "
                  "at the ~50 rad/s loop bandwidth", min=1e-9),
        *_SHARED,
        local("kp_adapted", "V/N", "fuzzy-adapted proportional gain"),
        local("ki_adapted", "V/(N.s)", "fuzzy-adapted integral gain"),
        local("kd_adapted", "V.s/N", "fuzzy-adapted derivative gain"),
        local("integral_voltage", "V", "integral term ∫Ki e dt"),
    ]

    def start(self, time):
        super().start(time)
        v = self.values
        v[self.i_kp_adapted], v[self.i_ki_adapted], v[self.i_kd_adapted] = v[self.i_kp], v[self.i_ki], v[self.i_kd]

    def force_law(self, time, dt, force):
        v = self.values
        e, de = self.error_and_rate(dt, force)
        i, wi = _triangular_pair(e / v[self.i_error_scale])
        j, wj = _triangular_pair(de / v[self.i_rate_scale])
        kp = v[self.i_kp] * _fuzzy(_FUZZY_KP, i, wi, j, wj)
        ki = v[self.i_ki] * _fuzzy(_FUZZY_KI, i, wi, j, wj)
        kd = v[self.i_kd] * _fuzzy(_FUZZY_KD, i, wi, j, wj)
        v[self.i_kp_adapted], v[self.i_ki_adapted], v[self.i_kd_adapted] = kp, ki, kd
        u = self.saturate(kp * e + self.u_integral + ki * e * dt + kd * de, e, ki, dt)
        v[self.i_integral_voltage] = self.u_integral
        return u


# -- 3./4. neural-network adaptive control -----------------------------------------------------------


class NetworkAdaptive(BaselineController):
    """PI force law plus a network compensator on z = (e/error_scale, ė/rate_scale) (each clipped
    to ±1): u = Kp e + Ki ∫e + Ŵᵀφ(z). The weights start at zero and adapt online by the
    σ-modified gradient (Lyapunov) law  dŴ/dt = γ (φ(z) s − σ Ŵ),  s = (e + c ė)/error_scale the
    filtered error, with |Ŵ_i| ≤ weight_limit; adaptation pauses while the output saturates in the
    direction of s (anti-windup of the weights). Subclasses give the basis φ as two per-axis basis
    vectors whose outer product is φ (tensor-product network)."""

    NETWORK = [
        parameter("kp", 0.15, "V/N", "proportional gain of the PI part (below the PID's: the network adds "
                  "loop gain)", min=0.0),
        parameter("ki", 0.4, "V/(N.s)", "integral gain of the PI part (a third of the PID's: the network's "
                  "centre nodes supply the rest of the integral action)", min=0.0),
        parameter("error_scale", 10.0, "N", "force error mapped to z = ±1 (half the 20 N tracking reference)",
                  min=1e-9),
        parameter("rate_scale", 500.0, "N/s", "error rate mapped to z = ±1 (a 10 N error at ~50 rad/s)",
                  min=1e-9),
        parameter("surface_rate_weight", 0.01, "s", "c of the adaptation error s = (e + c ė)/error_scale "
                  "(c = 1/(100 rad/s): the rate counts above the loop bandwidth)", min=0.0),
        parameter("leakage", 0.5, "1/s", "σ-modification: the weights decay at this rate where no error drives "
                  "them (bounded weights under noise and unmodelled dynamics; 2 s memory)", min=0.0),
        parameter("weight_limit", 2.0, "V", "bound of each weight (projection); the drive needs ~2 V to cut",
                  min=0.0),
        *_SHARED,
        local("integral_voltage", "V", "integral term Ki ∫e"),
        local("network_voltage", "V", "network output Ŵᵀφ(z)"),
        local("weight_norm", "V", "Euclidean norm of the adapted weights abs(Ŵ) (0 at the start)"),
    ]

    def basis_axis(self, z: float, out: np.ndarray) -> None:
        raise NotImplementedError

    def start(self, time):
        super().start(time)
        n = self.basis_size
        self.weights = np.zeros((n, n))
        self._phi_e = np.zeros(n)
        self._phi_de = np.zeros(n)
        self._phi = np.zeros((n, n))
        self.values[self.i_weight_norm] = 0.0
        self.values[self.i_network_voltage] = 0.0

    def force_law(self, time, dt, force):
        v = self.values
        e, de = self.error_and_rate(dt, force)
        scale = v[self.i_error_scale]
        self.basis_axis(clamp(e / scale, 1.0), self._phi_e)
        self.basis_axis(clamp(de / v[self.i_rate_scale], 1.0), self._phi_de)
        phi = np.outer(self._phi_e, self._phi_de, out=self._phi)
        W = self.weights
        u_nn = float(np.vdot(W, phi))
        ki = v[self.i_ki]
        u_unclamped = v[self.i_kp] * e + self.u_integral + ki * e * dt + u_nn
        u = self.saturate(u_unclamped, e, ki, dt)
        s = (e + v[self.i_surface_rate_weight] * de) / scale
        if u == u_unclamped or (u_unclamped > 0) != (s > 0):
            gamma_dt = v[self.i_adaptation_gain] * dt
            W *= 1.0 - gamma_dt * v[self.i_leakage]
            phi *= gamma_dt * s
            W += phi
            limit = v[self.i_weight_limit]
            np.clip(W, -limit, limit, out=W)
        v[self.i_integral_voltage] = self.u_integral
        v[self.i_network_voltage] = u_nn
        v[self.i_weight_norm] = math.sqrt(float(np.vdot(W, W)))
        return u


@register_block("rbf_adaptive")
class RBFAdaptive(NetworkAdaptive):
    """Neural-network adaptive force control (paper Table 2, NN-WSMA): PI + Gaussian radial-basis
    network on (e, ė), 5×5 centres on the grid {-1, -0.5, 0, 0.5, 1}², width ``rbf_width``
    (h = exp(−abs(z − c)²/(2 b²)), separable so it is the outer product of per-axis Gaussians).
    Adapts: the 25 weights (``weight_norm``, ``network_voltage``), from zero."""

    VARIABLES = NetworkAdaptive.NETWORK + [
        parameter("adaptation_gain", 10.0, "V/s", "γ of the weight law (with s = e/error_scale: a 10 N error "
                  "moves a fully active weight by 10 V/s, an integral action ~1 V/(N·s) at the centre, the "
                  "PID's order; 3 V/s recovered slower from the stiffness jump in the tuning runs)", min=0.0),
        parameter("rbf_width", 0.5, "1", "Gaussian width b in normalised units: one grid spacing, so "
                  "neighbouring nodes overlap (smooth interpolation)", min=1e-9),
    ]
    basis_size = 5

    def start(self, time):
        super().start(time)
        self._centres = [-1.0, -0.5, 0.0, 0.5, 1.0]

    def basis_axis(self, z, out):
        inv = 0.5 / self.values[self.i_rbf_width] ** 2
        for k, c in enumerate(self._centres):
            out[k] = math.exp(-inv * (z - c) * (z - c))


def _bspline(order: int, x: float) -> float:
    """Cardinal B-spline N_order on [0, order] (Cox–de Boor recursion)."""
    if order == 1:
        return 1.0 if 0.0 <= x < 1.0 else 0.0
    return (x * _bspline(order - 1, x) + (order - x) * _bspline(order - 1, x - 1.0)) / (order - 1)


def chui_wang_wavelet_table(order: int = 4, points_per_unit: int = 200) -> tuple[np.ndarray, float]:
    """Samples of the semi-orthogonal B-spline wavelet of Chui and Wang,
    ψ_m(x) = Σ_{n=0}^{3m−2} q_n N_m(2x − n),  q_n = (−1)^n 2^{1−m} Σ_{l=0}^{m} C(m, l) N_{2m}(n − l + 1),
    support [0, 2m − 1], symmetric about (2m − 1)/2 for even m; normalised to max abs ψ = 1.
    Returns the table on [0, 2m − 1] and the samples per unit."""
    q = [(-1) ** n * 2.0 ** (1 - order) * sum(math.comb(order, l) * _bspline(2 * order, n - l + 1.0)
                                              for l in range(order + 1)) for n in range(3 * order - 1)]
    xs = np.linspace(0.0, 2 * order - 1, (2 * order - 1) * points_per_unit + 1)
    table = np.array([sum(qn * _bspline(order, 2.0 * x - n) for n, qn in enumerate(q)) for x in xs])
    return table / np.max(np.abs(table)), float(points_per_unit)


_WAVELET_TABLE = None


@register_block("bspline_wavelet_adaptive")
class BSplineWaveletAdaptive(NetworkAdaptive):
    """B-spline wavelet neural-network adaptive force control (paper Table 2, BWNN-WSMA): PI + a
    tensor-product network of cubic B-spline wavelets on (e, ė). The mother wavelet is Chui and
    Wang's semi-orthogonal cubic B-spline wavelet ψ_4 (support [0, 7], symmetric about 3.5), here
    centred: ψ(x) = ψ_4(x + 3.5). Per axis the basis is the coarse cubic B-spline scaling function
    N_4(a z + 2) (a bias node, support abs(z) < 2/a) and the wavelets ψ_{j,k}(z) = ψ(2^j a z − k) on the
    dyadic grid of levels j = 0 (k = −2..2, centres k/a) and j = 1 (k = −4..4, centres k/(2a)), whose
    centres cover [−1, 1] for a = 2; the network is the outer product of the two axes' 15 functions
    (225 weights). Adapts: all weights, from zero."""

    VARIABLES = NetworkAdaptive.NETWORK + [
        parameter("adaptation_gain", 10.0, "V/s", "γ of the weight law (as rbf_adaptive)", min=0.0),
        parameter("wavelet_dilation", 2.0, "1", "a: level-0 dilation; a wavelet of level j spans 7/(2^j a) "
                  "normalised units and the level-0 centres are 1/a apart (a = 2: five on [−1, 1])", min=1e-9),
    ]

    _levels = ((1.0, (-2, -1, 0, 1, 2)), (2.0, (-4, -3, -2, -1, 0, 1, 2, 3, 4)))
    basis_size = 1 + 5 + 9

    def start(self, time):
        global _WAVELET_TABLE
        if _WAVELET_TABLE is None:
            _WAVELET_TABLE = chui_wang_wavelet_table()
        table, self._per_unit = _WAVELET_TABLE
        self._table = table.tolist()  # plain floats: cheap scalar look-ups
        self._scaling_peak = _bspline(4, 2.0)
        super().start(time)

    def _psi(self, x: float) -> float:
        """ψ_4(x + 3.5) by linear interpolation of the table (0 outside the support)."""
        position = (x + 3.5) * self._per_unit
        t = self._table
        if position <= 0.0 or position >= len(t) - 1:
            return 0.0
        i = int(position)
        return t[i] + (position - i) * (t[i + 1] - t[i])

    def basis_axis(self, z, out):
        x = self.values[self.i_wavelet_dilation] * z
        out[0] = _bspline(4, x + 2.0) / self._scaling_peak
        k = 1
        for scale, translations in self._levels:
            for t in translations:
                out[k] = self._psi(scale * x - t)
                k += 1


# -- 5. logarithmic sliding mode ---------------------------------------------------------------------


@register_block("log_sliding_mode")
class LogSlidingMode(BaselineController):
    """Logarithmic sliding-mode force control (paper Table 2, LSM-WSMA). Sliding surface
    s = e + λ ∫e dt; with the design model ḟ = k̂ (b_v u − f/d) the equivalent control is
    u_eq = (f_r/d + (ḟ_r + λ e)/k̂)/b_v, and the logarithmic reaching law adds
    u_r = K sat(s/φ) ln(1 + abs(s)/φ): compressive at large abs(s) (the voltage grows only with ln),
    linear with slope K/φ inside the boundary layer φ, so no chattering. The switching gain adapts:
    dK/dt = γ_K (abs(s)/φ − 1) outside the boundary layer (the error is not contained: raise K), a
    leak −σ_K (K − K_min) inside it, K ∈ [K_min, K_max]. ∫e stops while u saturates toward s.
    Adapts: K (local ``switching_gain``)."""

    VARIABLES = [
        parameter("lam", 20.0, "1/s", "λ of the surface s = e + λ∫e: on the surface the error decays at "
                  "20 rad/s; through u_eq it is also a proportional gain λ/(k̂ b_v) = 0.29 V/N (tuned: 6 and 12 "
                  "were sluggish, 30-40 amplify sensor noise)", min=0.0),
        parameter("k_nominal", 5e4, "N/m", "k̂ of the equivalent control: the insulation's nominal contact "
                  "stiffness (CablePlant.k_insulation); a stiffer cable is the uncertainty the reaching "
                  "law must cover", min=1e-9),
        parameter("speed_per_volt", 1.36e-3, "m/(s.V)", "b_v of the equivalent control: no-load blade speed per "
                  "volt (ServoMotor + GearTrain defaults)", min=1e-12),
        parameter("boundary_layer", 1.0, "N", "φ: width of the boundary layer (5 % of the 20 N reference; "
                  "2 N was slower to converge)", min=1e-9),
        parameter("gain_initial", 0.2, "V", "K at the start (slope K/φ = 0.2 V/N inside the layer, the PID's kp)",
                  min=0.0),
        parameter("gain_min", 0.1, "V", "lower bound of K (the leak's target)", min=0.0),
        parameter("gain_max", 0.3, "V", "upper bound of K: with the λ term a slope of ~0.6 V/N, still stable "
                  "at ten times the stiffness in the tuning runs", min=0.0),
        parameter("gain_rate", 0.05, "V/s", "γ_K: K rises this fast per boundary-layer width of excess abs(s)",
                  min=0.0),
        parameter("gain_leak", 0.5, "1/s", "σ_K: K returns to K_min at this rate inside the layer", min=0.0),
        *_SHARED,
        local("switching_gain", "V", "adapted switching gain K"),
        local("sliding_variable", "N", "s = e + λ∫e"),
        local("equivalent_voltage", "V", "u_eq"),
    ]

    def start(self, time):
        super().start(time)
        self.gain = self.values[self.i_gain_initial]
        self.values[self.i_switching_gain] = self.gain

    def _reset_force_law(self):
        super()._reset_force_law()
        self.error_integral = 0.0
        self.last_reference = None

    def on_contact(self, time, force):
        self._reset_force_law()

    def force_law(self, time, dt, force):
        v = self.values
        e, _ = self.error_and_rate(dt, force)
        f_ref = v[self.i_f_ref]
        ref_rate = 0.0 if self.last_reference is None or dt <= 0 else (f_ref - self.last_reference) / dt
        self.last_reference = f_ref
        lam, phi = v[self.i_lam], v[self.i_boundary_layer]
        s = e + lam * (self.error_integral + e * dt)
        u_eq = f_ref / v[self.i_stall_force_per_volt] + (ref_rate + lam * e) / (
            v[self.i_k_nominal] * v[self.i_speed_per_volt])
        magnitude = abs(s)
        u_r = self.gain * (1.0 if s > phi else -1.0 if s < -phi else s / phi) * math.log1p(magnitude / phi)
        u_unclamped = u_eq + u_r
        limit = v[self.i_u_limit]
        u = clamp(u_unclamped, limit)
        if u == u_unclamped or (u_unclamped > 0) != (s > 0):
            self.error_integral += e * dt
        # gain adaptation
        if magnitude > phi:
            self.gain += v[self.i_gain_rate] * (magnitude / phi - 1.0) * dt
        else:
            self.gain -= v[self.i_gain_leak] * (self.gain - v[self.i_gain_min]) * dt
        self.gain = min(max(self.gain, v[self.i_gain_min]), v[self.i_gain_max])
        v[self.i_switching_gain] = self.gain
        v[self.i_sliding_variable] = s
        v[self.i_equivalent_voltage] = u_eq
        return u
