"""Force controllers as Python blocks, with one shared interface (:class:`ForceController`).

Every controller reads the measured contact force ``f`` [N], the blade position ``x`` [m] and the
reference force ``f_ref`` [N], and writes the motor voltage ``u`` [V]. What they share, and every
controller honours:

- the sample period (``sample_period``, a multiple of the macro step; 0 = every step);
- the force sensor: seeded Gaussian noise (``sensor_noise`` [N] std, ``noise_seed``), quantization
  (``quantization`` [N]) and a first-order filter (``sensor_filter_tau`` [s]);
- the operation's phases: *approach* in position control at a limited speed until first contact
  (``contact_force``), *force control* (the controller's own law), *hold* once the conductor is
  detected, and *retract* when the tunable parameter ``retract`` is set to 1 (the screw is reversed
  and the blade returns to ``retract_position``);
- the voltage limit ``u_limit`` and an inner PID position loop with anti-windup for those controllers
  that command a position (impedance control: DESIGN.md "Controller").

The sign convention is DESIGN.md's: x positive into the cable, f >= 0 compressive.
The RLS-impedance controller and the general (fixed-parameter) impedance controller are here; the
other baselines of the paper's Table 2 are in :mod:`cosim.wirestripper.baselines`; the plain
position-controlled feed :class:`PositionFeed` is here too.
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import PythonBlock, clamp, input_, local, output, parameter, register_block

APPROACH, FORCE_CONTROL, HOLD, RETRACT = 0.0, 1.0, 2.0, 3.0


class PositionLoop:
    """PID from position error [m] to voltage [V], clamped to ±limit, with conditional integration
    (the integrator stops while the output saturates in the error's direction)."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.integral = 0.0
        self.last_error = None

    def voltage(self, error: float, dt: float, kp: float, ki: float, kd: float, limit: float) -> float:
        derivative = 0.0 if self.last_error is None or dt <= 0 else (error - self.last_error) / dt
        self.last_error = error
        unclamped = kp * error + ki * (self.integral + error * dt) + kd * derivative
        u = clamp(unclamped, limit)
        if u == unclamped or (unclamped > 0) != (error > 0):
            self.integral += error * dt
        self.saturated = u != unclamped
        return u


@register_block("position_feed")
class PositionFeed(PythonBlock):
    """Position-controlled radial feed: the blade reference moves from its start at `feed_speed`
    to `target_position` (after `start_delay`) and a PID loop turns the position error into the motor
    voltage, clamped to ±u_limit with conditional-integration anti-windup. No force control: the
    plain feed the force controllers are compared against. Gains: DESIGN.md's prototype PID."""

    VARIABLES = [
        parameter("feed_speed", 2e-3, "m/s", "speed of the position reference", min=0.0),
        parameter("target_position", 1.5e-3, "m", "final blade position (blade starts at 0; surface at 1 mm)"),
        parameter("start_delay", 0.0, "s", "time before the reference starts to move", min=0.0),
        parameter("kp", 1e5, "V/m", "proportional gain (DESIGN.md prototype)", min=0.0),
        parameter("ki", 1e6, "V/(m.s)", "integral gain (DESIGN.md prototype)", min=0.0),
        parameter("kd", 0.0, "V.s/m", "derivative gain", min=0.0),
        parameter("u_limit", 12.0, "V", "voltage limit (the motor's supply)", min=0.0),
        input_("x", "m", "measured blade position"),
        input_("f", "N", "measured contact force (recorded only)"),
        output("u", "V", "motor voltage command"),
        local("x_ref", "m", "blade position reference"),
        local("position_error", "m", "x_ref - x"),
    ]
    FEEDTHROUGH = {"u": ("x",)}

    def start(self, time):
        self.loop = PositionLoop()
        self._last_time = time

    def compute(self, time):
        v = self.values
        elapsed = max(0.0, time - self.start_time - v[self.i_start_delay])
        target = v[self.i_target_position]
        x_ref = min(target, v[self.i_feed_speed] * elapsed) if target >= 0 else max(
            target, -v[self.i_feed_speed] * elapsed)
        error = x_ref - v[self.i_x]
        dt = time - self._last_time
        self._last_time = time
        u = self.loop.voltage(error, dt, v[self.i_kp], v[self.i_ki], v[self.i_kd], v[self.i_u_limit])
        v[self.i_u] = u
        v[self.i_x_ref] = x_ref
        v[self.i_position_error] = error


class ForceController(PythonBlock):
    """Base class: sensor model, phases, position loop. Subclasses implement :meth:`force_law`
    (called every sample in the force-control phase) and may extend :meth:`start`."""

    COMMON = PythonBlock.COMMON + [
        parameter("u_limit", 12.0, "V", "voltage limit (ServoMotor.u_max)", min=0.0),
        parameter("sensor_noise", 0.0, "N", "standard deviation of the force-sensor noise", min=0.0),
        parameter("noise_seed", 1.0, "1", "seed of the sensor noise (deterministic)"),
        parameter("quantization", 0.0, "N", "force-sensor resolution; 0 = none", min=0.0),
        parameter("sensor_filter_tau", 0.0, "s", "time constant of the first-order sensor filter; 0 = none",
                  min=0.0),
        parameter("approach_speed", 2e-3, "m/s", "blade speed limit before contact (a full-speed impact "
                  "overshoots by up to ~280 N, DESIGN.md)", min=0.0),
        parameter("contact_force", 0.5, "N", "measured force that counts as first contact: low, since the "
                  "surface located there (x − f/k_env_initial) is off by f/k_insulation − f/k_env_initial", min=0.0),
        parameter("kp_position", 1e5, "V/m", "inner position loop: proportional gain (DESIGN.md prototype)"),
        parameter("ki_position", 1e6, "V/(m.s)", "inner position loop: integral gain (DESIGN.md prototype)"),
        parameter("kd_position", 0.0, "V.s/m", "inner position loop: derivative gain"),
        parameter("retract", 0.0, "1", "set to 1 (an event) to reverse the screw and return the blade",
                  variability="tunable"),
        parameter("retract_position", 0.0, "m", "where the blade returns to"),
        parameter("detect_conductor", 0.0, "1", "1: hold the radial feed when the conductor is detected"),
        parameter("k_env_initial", 5e4, "N/m", "initial (general impedance: fixed) environment stiffness k̂_env; "
                  "also locates the surface at first contact", min=0.0),
        parameter("insulation_thickness_measured", 0.0, "m", "insulation thickness from the stripper's diameter "
                  "measurement ((outer − conductor diameter)/2); 0 = unknown, no depth stop", min=0.0),
        parameter("stop_margin", 25e-6, "m", "the feed holds this far short of the measured thickness: half "
                  "the 50 um residue the rotary strip tolerates", min=0.0),
        input_("f", "N", "measured contact force"),
        input_("x", "m", "measured blade position"),
        input_("f_ref", "N", "reference force f_r"),
        output("u", "V", "motor voltage command"),
        local("f_measured", "N", "force after the sensor model (noise, quantization, filter)"),
        local("x_d", "m", "position command of the inner loop (where used)"),
        local("phase", "1", "0 approach, 1 force control, 2 hold (conductor detected), 3 retract"),
        local("surface_at_contact", "m", "insulation surface located at first contact"),
    ]
    FEEDTHROUGH = {"u": ("f", "x", "f_ref")}

    def start(self, time):
        self._rng = np.random.default_rng(int(self.values[self.i_noise_seed]))
        self._filtered = None
        self._last_time = time
        self.loop = PositionLoop()
        self.values[self.i_phase] = APPROACH
        self.values[self.i_x_d] = self.values[self.i_x]
        self.values[self.i_surface_at_contact] = math.nan

    # -- shared pieces --

    def measure(self, force: float, dt: float) -> float:
        v = self.values
        if v[self.i_sensor_noise] > 0:
            force += v[self.i_sensor_noise] * self._rng.standard_normal()
        q = v[self.i_quantization]
        if q > 0:
            force = q * math.floor(force / q + 0.5)
        tau = v[self.i_sensor_filter_tau]
        if tau > 0 and self._filtered is not None and dt > 0:
            force = self._filtered + (force - self._filtered) * (1.0 - math.exp(-dt / tau))
        self._filtered = force
        return force

    def track_position(self, x_target: float, dt: float, speed_limit: float | None = None) -> float:
        """Move the position command toward x_target (at most speed_limit) and return the voltage."""
        v = self.values
        if speed_limit is not None:
            step = speed_limit * dt
            x_d = v[self.i_x_d]
            x_target = min(max(x_target, x_d - step), x_d + step)
        v[self.i_x_d] = x_target
        return self.loop.voltage(x_target - v[self.i_x], dt, v[self.i_kp_position], v[self.i_ki_position],
                                 v[self.i_kd_position], v[self.i_u_limit])

    def compute(self, time):
        v = self.values
        dt = time - self._last_time
        self._last_time = time
        f = self.measure(v[self.i_f], dt)
        v[self.i_f_measured] = f
        phase = v[self.i_phase]
        if v[self.i_retract] >= 0.5 and phase != RETRACT:
            phase = RETRACT
            v[self.i_x_d] = v[self.i_x]
            self.loop.reset()
        if phase == APPROACH and f > v[self.i_contact_force]:
            phase = FORCE_CONTROL
            v[self.i_surface_at_contact] = v[self.i_x] - f / v[self.i_k_env_initial]
            self.on_contact(time, f)
        thickness = v[self.i_insulation_thickness_measured]
        if phase == FORCE_CONTROL and thickness > 0 and (
                v[self.i_x] - v[self.i_surface_at_contact] >= thickness - v[self.i_stop_margin]):
            # depth stop: the cut is (nearly) through the measured insulation; the blade holds here
            self.hold(v[self.i_x])
            phase = HOLD
        v[self.i_phase] = phase
        if phase == APPROACH:
            u = self.track_position(math.inf, dt, v[self.i_approach_speed])  # feed until contact
        elif phase == RETRACT:
            u = self.track_position(v[self.i_retract_position], dt, v[self.i_approach_speed])
        elif phase == HOLD:
            u = self.track_position(self.hold_position, dt)
        else:
            u = self.force_law(time, dt, f)
        v[self.i_u] = u

    def hold(self, position: float) -> None:
        """Stop the radial feed: hold `position` from now on."""
        self.values[self.i_phase] = HOLD
        self.hold_position = position

    # -- to implement --

    def on_contact(self, time: float, force: float) -> None:
        """First contact: initialise the force law (position command and filters are continuous)."""

    def force_law(self, time: float, dt: float, force: float) -> float:
        raise NotImplementedError


class ImpedanceController(ForceController):
    """Impedance (admittance) control over the stiff position servo, paper Eq. 2-3, 10 and DESIGN.md:

        m ë_f + b ė_f + k e_f = f_r − f   (e_f = x_f, the position correction)
        x_r = f_r / k̂_env + x_e            (paper Eq. 10)
        x_d = x_r + x_f,  u = PID(x_d − x)

    With ``identify`` = 1 the environment model f = k_env (x − x_e) is identified online by RLS with
    forgetting factor (paper Eq. 4–8, 13): the scalar regressor x − x_e with x_e known, or — with
    ``estimate_surface`` = 1, needed once cutting moves the surface — the regressor [x, 1] so that x_e
    is identified together with k_env. The forgetting factor moves toward 1 while the prediction error
    is below its running mean; identification pauses when the sample-period mean force is within
    ``stop_tolerance`` of f_r and resumes when the error exceeds ``restart_tolerance``. The impedance
    gains are scheduled on k̂_env (m, b, k scaled by k̂/k_nominal), which keeps the closed-loop poles
    where they are on the insulation also on conductor-like stiffness.
    With ``identify`` = 0 (the general impedance controller) k̂_env and x_e stay fixed and the steady
    force error is f − f_r = f_r k/(k + k_env)(k_env/k̂_env − 1) (DESIGN.md).
    """

    VARIABLES = [
        parameter("m_impedance", 20.0, "kg", "impedance mass m (DESIGN.md prototype)", min=0.0),
        parameter("b_impedance", 1.25e4, "N.s/m", "impedance damping b (DESIGN.md prototype)", min=0.0),
        parameter("k_impedance", 1e4, "N/m", "impedance stiffness k (DESIGN.md prototype)", min=0.0),
        parameter("surface_position", 1e-3, "m", "environment rest position x_e (insulation surface)"),
        parameter("identify", 1.0, "1", "1: identify k_env online by RLS; 0: general impedance (fixed)"),
        parameter("estimate_surface", 0.0, "1", "1: identify x_e with k_env (regressor [x, 1])"),
        parameter("schedule_gains", 1.0, "1", "1: scale m, b, k with k̂_env / k_env_initial"),
        parameter("forgetting", 0.95, "1", "RLS forgetting factor λ at (re)start (DESIGN.md prototype)",
                  min=0.0, max=1.0),
        parameter("forgetting_rate", 0.05, "1", "share of (1 − λ) by which λ moves toward 1 per sample "
                  "while the prediction error is below its running mean", min=0.0, max=1.0),
        parameter("forgetting_max", 0.999, "1", "upper bound of the adaptive forgetting factor (a memory of "
                  "~1000 samples)", min=0.0, max=1.0),
        parameter("p_initial", 1e12, "1", "initial RLS covariance P0 (DESIGN.md prototype)", min=0.0),
        parameter("change_factor", 5.0, "1", "a prediction error this many times its running mean is a change "
                  "of the environment: the covariance is reset to P0", min=1.0),
        parameter("rls_min_force", 2.0, "N", "RLS updates only while f exceeds this", min=0.0),
        parameter("rls_min_deflection", 20e-6, "m", "... and x − x_e exceeds this (DESIGN.md prototype)"),
        parameter("stop_tolerance", 1e-3, "N", "identification stops when the sample mean force is this close "
                  "to f_r (paper §3.3)", min=0.0),
        parameter("restart_tolerance", 0.5, "N", "identification resumes when |f − f_r| exceeds this", min=0.0),
        parameter("rls_min_step", 2e-6, "m", "with estimate_surface: update only after the blade moved this far "
                  "since the last update (excitation; a cut advancing at constant force carries none)", min=0.0),
        parameter("k_env_min", 1e4, "N/m", "lower bound of the k̂_env the impedance uses (DESIGN.md insulation range)",
                  min=0.0),
        parameter("k_env_max", 2e7, "N/m", "upper bound of the k̂_env the impedance uses (above the conductor range)",
                  min=0.0),
        parameter("conductor_stiffness", 1e6, "N/m", "k̂_env above this means the blade is on the conductor",
                  min=0.0),
        parameter("detect_updates", 2.0, "1", "... on this many consecutive RLS updates", min=1.0),
        parameter("hold_backoff", 10e-6, "m", "on conductor detection the feed holds this far behind x", min=0.0),
        local("k_env_estimate", "N/m", "identified environment stiffness k̂_env"),
        local("surface_estimate", "m", "identified environment rest position x̂_e"),
        local("x_r", "m", "reference position f_r/k̂_env + x_e (paper Eq. 10)"),
        local("x_f", "m", "impedance-filter position correction"),
        local("forgetting_factor", "1", "current RLS forgetting factor λ"),
        local("identifying", "1", "1 while RLS updates"),
    ]

    def start(self, time):
        super().start(time)
        v = self.values
        self.k_hat = v[self.i_k_env_initial]
        self.x_e = v[self.i_surface_position]
        self.x_f = 0.0
        self.v_f = 0.0
        self.lam = v[self.i_forgetting]
        self.error_mean = None
        self.identifying = v[self.i_identify] >= 0.5
        self.force_sum, self.force_count = 0.0, 0
        self.k_raw = self.k_hat
        self.x_last_update = -math.inf
        self.above_conductor = 0  # consecutive RLS updates above conductor_stiffness
        # RLS state: scalar (k) or two parameters (k, c) with f = k x + c, x in mm for conditioning
        self.theta = np.array([self.k_hat * 1e-3, -self.k_hat * self.x_e])  # [N/mm, N]
        self._reset_covariance()  # P0, scaled to the mm regressor for the two-parameter model
        self._publish_estimates()

    def _publish_estimates(self):
        v = self.values
        v[self.i_k_env_estimate] = self.k_hat
        v[self.i_surface_estimate] = self.x_e
        v[self.i_forgetting_factor] = self.lam
        v[self.i_identifying] = 1.0 if self.identifying else 0.0

    def on_contact(self, time, force):
        v = self.values
        if v[self.i_estimate_surface] >= 0.5:
            # the surface is where first contact happened (less what the contact force compressed)
            self.x_e = v[self.i_x] - force / self.k_hat
            self.theta[:] = (self.k_hat * 1e-3, -self.k_hat * self.x_e)
        x_r = v[self.i_f_ref] / self.k_hat + self.x_e
        self.x_f = v[self.i_x_d] - x_r  # the command stays continuous through the switch
        self.v_f = 0.0

    def _rls_update(self, x: float, force: float) -> None:
        """One recursive-least-squares step with forgetting (paper Eq. 4-8, 13)."""
        v = self.values
        lam = self.lam
        if v[self.i_estimate_surface] >= 0.5:
            phi = np.array([x * 1e3, 1.0])  # regressor [x in mm, 1]
            P = self.P
            Pphi = P @ phi
            gain = Pphi / (lam + phi @ Pphi)
            error = force - phi @ self.theta
            self.theta += gain * error
            self.P = (P - np.outer(gain, Pphi)) / lam
            k_new = self.theta[0] * 1e3
            self.k_raw = k_new
            if k_new > 0:
                self.k_hat = k_new
                self.x_e = -self.theta[1] / k_new
        else:
            phi = x - self.x_e
            P = self.P_scalar
            gain = P * phi / (lam + phi * P * phi)
            error = force - self.k_hat * phi
            self.k_hat = max(self.k_hat + gain * error, 1.0)
            self.k_raw = self.k_hat
            self.P_scalar = (P - gain * phi * P) / lam
        # adaptive forgetting (paper §3.3): toward 1 while the error is below its running mean; a
        # sudden error far above it is a change of the environment: forget and reset the covariance
        magnitude = abs(error)
        if self.error_mean is None:
            self.error_mean = magnitude
        if magnitude < self.error_mean:
            self.lam = min(lam + v[self.i_forgetting_rate] * (1.0 - lam), v[self.i_forgetting_max])
        else:
            self.lam = v[self.i_forgetting]
            if magnitude > v[self.i_change_factor] * max(self.error_mean, 1e-3):
                self._reset_covariance()
        self.error_mean = 0.95 * self.error_mean + 0.05 * magnitude

    def _reset_covariance(self) -> None:
        p0 = self.values[self.i_p_initial]
        self.P = np.diag([p0 * 1e-6, p0 * 1e-6])
        self.P_scalar = p0

    def force_law(self, time, dt, force):
        v = self.values
        f_ref, x = v[self.i_f_ref], v[self.i_x]
        surface = v[self.i_estimate_surface] >= 0.5
        # identification: RLS while informative, paused when the mean force meets f_r
        if v[self.i_identify] >= 0.5:
            self.force_sum += force
            self.force_count += 1
            if self.identifying:
                mean = self.force_sum / self.force_count
                if abs(mean - f_ref) <= v[self.i_stop_tolerance]:
                    self.identifying = False
                elif force > v[self.i_rls_min_force] and x - self.x_e > v[self.i_rls_min_deflection] and (
                        not surface or abs(x - self.x_last_update) >= v[self.i_rls_min_step]):
                    self._rls_update(x, force)
                    self.x_last_update = x
                    self.force_sum, self.force_count = 0.0, 0
                    self.above_conductor = self.above_conductor + 1 if self.k_raw > v[self.i_conductor_stiffness] else 0
            elif abs(force - f_ref) > v[self.i_restart_tolerance]:
                self.identifying = True
                self.lam = v[self.i_forgetting]
                self._reset_covariance()
                self.force_sum, self.force_count = 0.0, 0
        self._publish_estimates()
        if v[self.i_detect_conductor] >= 0.5 and self.above_conductor >= v[self.i_detect_updates]:
            self.hold(x - v[self.i_hold_backoff])
            return self.track_position(self.hold_position, dt)
        # the stiffness the impedance works with: bounded, since a cut advancing at constant force
        # makes the identified local slope meaningless (near 0) until the conductor is reached
        k_env = min(max(self.k_hat, v[self.i_k_env_min]), v[self.i_k_env_max])
        if surface and force > v[self.i_rls_min_force]:
            x_e = x - force / k_env  # the (moving) groove bottom: blade less the elastic indentation
        else:
            x_e = self.x_e
        # impedance filter, implicit Euler (unconditionally stable at any k̂)
        scale = k_env / v[self.i_k_env_initial] if v[self.i_schedule_gains] >= 0.5 else 1.0
        m, b, k = (scale * v[self.i_m_impedance], scale * v[self.i_b_impedance], scale * v[self.i_k_impedance])
        x_r = f_ref / k_env + x_e
        if not (self.loop.last_error is not None and getattr(self.loop, "saturated", False)
                and (self.v_f > 0) == (self.loop.last_error > 0)):
            # guard: hold the filter while the voltage saturates in the direction x_f moves
            drive = f_ref - force
            self.v_f = (m * self.v_f + dt * (drive - k * self.x_f)) / (m + dt * b + dt * dt * k)
            self.x_f += dt * self.v_f
        v[self.i_x_r] = x_r
        v[self.i_x_f] = self.x_f
        return self.track_position(x_r + self.x_f, dt)


@register_block("rls_impedance")
class RLSImpedance(ImpedanceController):
    """The paper's method: impedance control with online RLS stiffness identification."""


GENERAL_FIXED = (("identify", 0.0), ("estimate_surface", 0.0), ("schedule_gains", 0.0))


@register_block("general_impedance")
class GeneralImpedance(ImpedanceController):
    """The paper's "general impedance": fixed k̂_env and x_e, fixed gains — no identification of any
    kind, whatever `identify`, `estimate_surface` or `schedule_gains` are set to."""

    def start(self, time):
        for key, value in GENERAL_FIXED:
            self.values[self.index[key]] = value
        super().start(time)
