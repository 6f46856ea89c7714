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
  that command a position (impedance control: docs/design.md "Controller").

The sign convention is docs/design.md's: x positive into the cable, f >= 0 compressive.
The RLS-impedance controller and the general (fixed-parameter) impedance controller are here; the
other baselines of the paper's Table 2 are in :mod:`cosim.wirestripper.baselines`; the plain
position-controlled feed :class:`PositionFeed` is here too.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np

from ..blocks import PythonBlock, clamp, input_, local, output, parameter, register_block
from .identification import EnvironmentIdentifier
from .supervisor import POSITION, STOP, CutForceEstimate, StopSupervisor, chord

# the cable the stripper is set up for (its task card: ACSR 150/20 under 3.3 mm of XLPE, paper Table 1): the
# conductor's radius and, where no thickness is measured, the nominal insulation [m]
CONDUCTOR_RADIUS, NOMINAL_INSULATION = 8.3e-3, 3.3e-3

APPROACH, FORCE_CONTROL, HOLD, RETRACT = 0.0, 1.0, 2.0, 3.0


@functools.cache
def _tuned_gains() -> dict:
    from .tuning import tuned_gains

    return tuned_gains()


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
    plain feed the force controllers are compared against. Gains: docs/design.md's prototype PID."""

    VARIABLES = [
        parameter("feed_speed", 2e-3, "m/s", "speed of the position reference", min=0.0),
        parameter("target_position", 1.5e-3, "m", "final blade position (blade starts at 0; surface at 1 mm)"),
        parameter("start_delay", 0.0, "s", "time before the reference starts to move", min=0.0),
        parameter("kp", 1e5, "V/m", "proportional gain (docs/design.md prototype)", min=0.0),
        parameter("ki", 1e6, "V/(m.s)", "integral gain (docs/design.md prototype)", min=0.0),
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
                  "overshoots by up to ~280 N, docs/design.md)", min=0.0),
        parameter("contact_force", 0.5, "N", "measured force that counts as first contact: low, since the "
                  "surface located there (x − f/k_env_initial) is off by f/k_insulation − f/k_env_initial", min=0.0),
        parameter("kp_position", 1e5, "V/m", "inner position loop: proportional gain (docs/design.md prototype)"),
        parameter("ki_position", 1e6, "V/(m.s)", "inner position loop: integral gain (docs/design.md prototype)"),
        parameter("kd_position", 0.0, "V.s/m", "inner position loop: derivative gain"),
        parameter("retract", 0.0, "1", "set to 1 (an event) to reverse the screw and return the blade",
                  variability="tunable"),
        parameter("retract_position", 0.0, "m", "where the blade returns to"),
        parameter("detect_conductor", 0.0, "1", "1: hold the radial feed when the conductor is detected: the force "
                  "exceeds the cut force the controller has identified (identified_cut_force) by conductor_margin"),
        parameter("detect_samples", 1.0, "1", "... on this many consecutive samples (one: the margin is some 50 "
                  "noise standard deviations of the load cell, and at a full-speed cut every millisecond of delay "
                  "is ~16 um further into the strands)", min=1.0),
        parameter("hold_backoff", 10e-6, "m", "on conductor detection the feed holds this far behind x", min=0.0),
        parameter("k_env_initial", 7.7e5, "N/m", "initial (general impedance: fixed) environment stiffness k̂_env, "
                  "and the one that locates the surface at first contact: the nominal cable's uncut insulation under "
                  "the tip (CablePlant.k_insulation 8.8e5 N/m) in series with the drive's axial chain "
                  "(GearTrain.axial_stiffness 6.0e6 N/m), what the encoder sees at first contact", min=1.0),
        parameter("insulation_thickness_measured", 0.0, "m", "insulation thickness from the stripper's diameter "
                  "measurement ((outer − conductor diameter)/2); 0 = unknown, no depth stop", min=0.0),
        parameter("stop_margin", 25e-6, "m", "the feed holds this far short of the measured thickness: half "
                  "the 50 um residue the rotary strip tolerates", min=0.0),
        parameter("supervise", 0.0, "1", "1: the identification-based stop of cosim.wirestripper.supervisor (cut to a "
                  "conservative depth, probe the groove, place the blade, until the residue's upper bound is within "
                  "residue_target) instead of the depth stop"),
        parameter("thickness_uncertainty", 168e-6, "m", "supervisor: standard deviation of "
                  "insulation_thickness_measured (cosim.wirestripper.study.thickness_measurement_std)", min=0.0),
        parameter("residue_target", 25e-6, "m", "supervisor: the upper bound of the residue it stops at (half "
                  "the 50 um the strip tolerates)", min=0.0),
        parameter("confidence_z", 2.0, "1", "supervisor: the bound is the estimate plus this many σ", min=0.0),
        parameter("probe_speed", 0.5e-3, "m/s", "supervisor: blade speed of the unloading probe", min=0.0),
        parameter("place_speed", 1e-3, "m/s", "supervisor: blade speed while it places the blade", min=0.0),
        parameter("conductor_margin", 0.5, "1", "conductor detection and supervisor: a force this share above the "
                  "identified cut force is the strands (a material that cuts at that force cannot carry more)",
                  min=0.0),
        input_("f", "N", "measured contact force"),
        input_("x", "m", "measured blade position"),
        input_("f_ref", "N", "reference force f_r"),
        output("u", "V", "motor voltage command"),
        local("f_measured", "N", "force after the sensor model (noise, quantization, filter)"),
        local("x_d", "m", "position command of the inner loop (where used)"),
        local("phase", "1", "0 approach, 1 force control, 2 hold (conductor detected), 3 retract"),
        local("surface_at_contact", "m", "insulation surface located at first contact"),
        local("supervisor_state", "1", "supervisor: 0 off, 1 cut, 2 unload, 3 probe, 4 place, 5 done"),
        local("residue_estimate", "m", "supervisor: identified residue t_measured − groove depth"),
        local("groove_depth_estimate", "m", "supervisor: groove bottom below the surface, from the last probe"),
        local("cut_force_estimate", "N", "the force the cut runs at, as the supervisor or the conductor detection "
              "identifies it"),
    ]
    FEEDTHROUGH = {"u": ("f", "x", "f_ref")}

    @classmethod
    def declared_variables(cls, tuned: bool = True):
        """The variables; with `tuned`, the gains of the last equal tuning (cosim/wirestripper/
        tuned_gains.toml, written by `cosim tune`) as their defaults."""
        specs = super().declared_variables()
        from ..blocks import BLOCKS

        # the gains were tuned for the registered block itself, not for a user's subclass of it
        gains = _tuned_gains().get(cls.block_name, {}) if tuned and BLOCKS.get(cls.block_name) is cls else {}
        return [replace(spec, start=gains[spec.name], description=f"{spec.description} [default: equal tuning, "
                        f"cosim tune; hand-set {spec.start:g}]") if spec.name in gains else spec for spec in specs]

    def start(self, time):
        self._rng = np.random.default_rng(int(self.values[self.i_noise_seed]))
        self._filtered = None
        self._last_time = time
        self.loop = PositionLoop()
        self.values[self.i_phase] = APPROACH
        self.values[self.i_x_d] = self.values[self.i_x]
        self.values[self.i_surface_at_contact] = math.nan
        self.supervisor = None  # created at first contact, with supervise = 1
        self._cut_force = None  # the cut-force estimate of the conductor detection, from first contact
        self._above = 0  # consecutive samples above the conductor threshold
        self._supervised = False  # the supervisor drives the position (probe, place)
        for name in ("residue_estimate", "groove_depth_estimate", "cut_force_estimate"):
            self.values[self.index[name]] = math.nan
        self.values[self.i_supervisor_state] = 0.0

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
            self._cut_force = CutForceEstimate(v[self.i_surface_at_contact], self.outer_radius())
            if v[self.i_supervise] >= 0.5:  # (without a measured thickness: to the strands)
                self.supervisor = StopSupervisor(
                    v[self.i_surface_at_contact], v[self.i_insulation_thickness_measured],
                    v[self.i_thickness_uncertainty], self.outer_radius(), target=v[self.i_residue_target],
                    z=v[self.i_confidence_z],
                    probe_speed=v[self.i_probe_speed], place_speed=v[self.i_place_speed],
                    conductor_margin=v[self.i_conductor_margin])
        thickness = v[self.i_insulation_thickness_measured]
        command = None
        if phase == FORCE_CONTROL and self.supervisor is not None:
            command = self.supervisor.step(v[self.i_x], f)
            self._publish_supervisor()
            if command.mode == STOP:
                self.hold(v[self.i_x])
                phase = HOLD
            elif command.mode == POSITION and not self._supervised:
                self._supervised = True  # from the force law to the supervisor's position control: bumpless
                v[self.i_x_d] = v[self.i_x]
                self.loop.reset()
        elif phase == FORCE_CONTROL and v[self.i_detect_conductor] >= 0.5 and self._conductor_reached(f):
            self.hold(v[self.i_x] - v[self.i_hold_backoff])
            phase = HOLD
        elif phase == FORCE_CONTROL and thickness > 0 and (
                v[self.i_x] - v[self.i_surface_at_contact] >= thickness - v[self.i_stop_margin]):
            # depth stop: the cut is (nearly) through the measured insulation; the blade holds here
            self.hold(v[self.i_x])
            phase = HOLD
        v[self.i_phase] = phase
        if phase == FORCE_CONTROL and command is not None and command.mode == POSITION:
            u = self.track_position(command.target, dt, command.speed)
        elif phase == APPROACH:
            u = self.track_position(math.inf, dt, v[self.i_approach_speed])  # feed until contact
        elif phase == RETRACT:
            u = self.track_position(v[self.i_retract_position], dt, v[self.i_approach_speed])
        elif phase == HOLD:
            u = self.track_position(self.hold_position, dt)
        else:
            u = self.force_law(time, dt, f)
        v[self.i_u] = u

    def outer_radius(self) -> float:
        """[m] the cable's outer radius as the stripper's clamp measures it: the conductor's nominal radius
        and the measured insulation thickness (the nominal cable's where none is measured)."""
        thickness = self.values[self.i_insulation_thickness_measured]
        return CONDUCTOR_RADIUS + (thickness if thickness > 0 else NOMINAL_INSULATION)

    def identified_cut_force(self, x: float, force: float) -> float:
        """[N] the force the cut runs at, as this controller identifies it (nan while unknown): by
        default the running mean of the force while the blade advances past the dent
        (cosim.wirestripper.supervisor.CutForceEstimate); a controller with its own identification of
        the environment overrides it."""
        estimate = self._cut_force
        estimate.update(x, force)
        return estimate.value if estimate.known else math.nan

    def _conductor_reached(self, force: float) -> bool:
        """The force exceeds the identified cut force by conductor_margin on detect_samples consecutive
        samples: a material that cuts at that force cannot carry more — the blade is on the strands."""
        v = self.values
        cut = self.identified_cut_force(v[self.i_x], force)
        v[self.i_cut_force_estimate] = cut
        self._above = self._above + 1 if cut == cut and force > (1.0 + v[self.i_conductor_margin]) * cut else 0
        return self._above >= v[self.i_detect_samples]

    def _publish_supervisor(self) -> None:
        v, supervisor = self.values, self.supervisor
        v[self.i_supervisor_state] = supervisor.state
        v[self.i_residue_estimate] = supervisor.residue_estimate
        v[self.i_groove_depth_estimate] = supervisor.groove_depth
        v[self.i_cut_force_estimate] = supervisor.cut_force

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
    """Impedance (admittance) control over the stiff position servo, paper Eq. 2-3, 10 and docs/design.md:

        m ë_f + b ė_f + k e_f = f_r − f   (e_f = x_f, the position correction)
        x_r = f_r / k̂_env + x̂_e            (paper Eq. 10)
        x_d = x_r + x_f,  u = PID(x_d − x)

    With ``identify`` = 1 the environment is identified online (:mod:`cosim.wirestripper.identification`):
    a spring k_env in series with a threshold element, so that k̂_env, the rest position x̂_e (the
    surface, then the groove bottom the cut leaves) and the cutting threshold f̂_yield come from RLS
    over period means of x and f, with forgetting driven by the prediction error's variance. Eq. 10
    uses the identified x̂_e: while the cut runs x_r − x = (f_r − f̂_yield)/k̂_env, the lead a
    reference above the cut force asks for. The paper's stop rule (§3.3): identification pauses once
    the mean force over ``stop_window`` is within ``stop_tolerance`` of f_r (a fraction of it: the
    paper's 0.001) and the model explains the data to the noise; it resumes when the mean over
    ``restart_window`` leaves f_r by ``restart_tolerance``. The impedance gains are scheduled on
    k̂_env (m, b, k scaled by k̂/k_env_initial), which keeps the closed-loop poles where they are on
    the insulation also on conductor-like stiffness. Its conductor detection (``detect_conductor``)
    compares the force with the identified threshold f̂_yield (:meth:`identified_cut_force`).
    With ``identify`` = 0 (the general impedance controller) k̂_env and x_e stay fixed and the steady
    force error is f − f_r = f_r k/(k + k_env)(k_env/k̂_env − 1) (docs/design.md).
    """

    VARIABLES = [
        parameter("m_impedance", 20.0, "kg", "impedance mass m (docs/design.md prototype)", min=0.0),
        parameter("b_impedance", 1.25e4, "N.s/m", "impedance damping b (docs/design.md prototype)", min=0.0),
        parameter("k_impedance", 1e4, "N/m", "impedance stiffness k (docs/design.md prototype)", min=0.0),
        parameter("surface_position", 1e-3, "m", "general impedance: the fixed environment rest position x_e"),
        parameter("identify", 1.0, "1", "1: identify the environment online by RLS; 0: general impedance (fixed)"),
        parameter("schedule_gains", 1.0, "1", "1: scale m, b, k with k̂_env / k_env_initial"),
        parameter("bumpless", 1.0, "1", "1: a change of the estimates shifts x_f by the opposite of the step it makes "
                  "in x_r = f_r/k̂ + x̂_e, so that the command stays continuous and the impedance filter carries the "
                  "step over; the rest position's advance by the flow rule passes (Eq. 10 follows the groove)"),
        parameter("identification_period", 5e-3, "s", "RLS updates on the means of x and f over this period "
                  "(the paper's sampling-period average)", min=0.0),
        parameter("p_initial", 1e12, "1/m2", "initial RLS covariance of k̂_env, normalised by the noise "
                  "(regressor Δx in m; docs/design.md prototype)", min=0.0),
        parameter("p_rest_initial", 1e6, "1", "initial covariance of the rest position x̂_e, in samples⁻¹ (≫ 1: no prior)", min=0.0),
        parameter("p_yield_initial", 1e4, "N2", "initial covariance of the threshold f̂_yield", min=0.0),
        parameter("memory", 1000.0, "1", "N0 of the variance-driven forgetting: λ = 1 − r/N0 while the error "
                  "is at the noise (r ≈ 1)", min=1.0),
        parameter("forgetting_min", 0.9, "1", "lower bound of λ (fast forgetting after a change)", min=0.0, max=1.0),
        parameter("forgetting_max", 0.9995, "1", "upper bound of λ", min=0.0, max=1.0),
        parameter("change_threshold", 10.0, "1", "an error this many noise standard deviations reopens the "
                  "covariance", min=1.0),
        parameter("identification_noise", 0.0, "N", "standard deviation of one force sample the identification "
                  "assumes; 0: the sensor's (sensor_noise, quantization/sqrt(12)), at least 0.01 N", min=0.0),
        parameter("encoder_resolution", 0.098e-6, "m", "blade travel per encoder count (GearTrain.encoder_resolution): "
                  "its quantization, k̂ q/sqrt(12), is noise on the elastic model's force", min=0.0),
        parameter("yield_ratio", 0.3, "1", "a period in which the blade advanced but the force rose by less than "
                  "this share of k̂ Δx is a yield (cut or dent) sample", min=0.0, max=1.0),
        parameter("rls_min_step", 0.5e-6, "m", "... when it advanced at least this (5 encoder counts)", min=0.0),
        parameter("rls_min_force", 2.0, "N", "RLS updates only while the period-mean force exceeds this", min=0.0),
        parameter("stop_tolerance", 1e-3, "1", "the stop rule: |mean f − f_r| within this fraction of f_r "
                  "(paper §3.3: 0.001)", min=0.0),
        parameter("stop_window", 0.1, "s", "... the mean taken over this window", min=0.0),
        parameter("stop_convergence", 3.0, "1", "... and the normalised prediction error r below this", min=0.0),
        parameter("restart_tolerance", 0.05, "1", "identification resumes when the mean force over restart_window "
                  "leaves f_r by this fraction of it", min=0.0),
        parameter("restart_window", 0.02, "s", "window of the restart test", min=0.0),
        parameter("k_env_min", 1e4, "N/m", "lower bound of the k̂_env the impedance uses (docs/design.md insulation range)",
                  min=0.0),
        parameter("k_env_max", 2e7, "N/m", "upper bound of the k̂_env the impedance uses (above the conductor range)",
                  min=0.0),
        local("k_env_estimate", "N/m", "identified environment stiffness k̂_env"),
        local("surface_estimate", "m", "identified environment rest position x̂_e (surface, then groove bottom)"),
        local("yield_force_estimate", "N", "identified threshold f̂_yield (the cut force); nan until seen"),
        local("x_r", "m", "reference position f_r/k̂_env + x̂_e (paper Eq. 10)"),
        local("x_f", "m", "impedance-filter position correction"),
        local("forgetting_factor", "1", "current RLS forgetting factor λ"),
        local("normalised_error", "1", "running mean of the squared prediction error over the noise variance"),
        local("identifying", "1", "1 while RLS updates (0 once the stop rule fired)"),
        local("regime", "1", "the last update: 1 elastic, 2 yield (cut or dent)"),
    ]

    def start(self, time):
        super().start(time)
        v = self.values
        self.k_hat = v[self.i_k_env_initial]
        self.x_e = v[self.i_surface_position]
        self.x_f = 0.0
        self.v_f = 0.0
        self.identifying = v[self.i_identify] >= 0.5
        self.identifier = None  # created at first contact
        self._yield_max, self._yield_depth = math.nan, math.nan  # the largest threshold and its depth [N], [m]
        self._k_env = None  # [N/m] the k̂ Eq. 10 used at the last sample
        self._reset_windows(time)
        sample = v[self.i_sensor_noise] ** 2 + v[self.i_quantization] ** 2 / 12.0
        self._sample_noise = max(v[self.i_identification_noise] or math.sqrt(sample), 0.01)
        self._publish_estimates()

    def _publish_estimates(self):
        v = self.values
        identifier = self.identifier
        v[self.i_k_env_estimate] = self.k_hat
        v[self.i_surface_estimate] = self.x_e
        v[self.i_yield_force_estimate] = identifier.f_yield if identifier is not None else math.nan
        v[self.i_forgetting_factor] = identifier.lam if identifier is not None else v[self.i_forgetting_max]
        v[self.i_normalised_error] = identifier.normalised_error if identifier is not None else math.nan
        v[self.i_regime] = identifier.regime if identifier is not None else 0.0
        v[self.i_identifying] = 1.0 if self.identifying else 0.0

    def on_contact(self, time, force):
        v = self.values
        if v[self.i_identify] >= 0.5:
            # the surface is where first contact happened, less what the contact force compressed
            self.x_e = v[self.i_x] - force / self.k_hat
            self.identifier = EnvironmentIdentifier(
                self.k_hat, self.x_e, p_stiffness=v[self.i_p_initial], p_rest=v[self.i_p_rest_initial],
                p_yield=v[self.i_p_yield_initial],
                memory=v[self.i_memory], forgetting_min=v[self.i_forgetting_min],
                forgetting_max=v[self.i_forgetting_max], change_threshold=v[self.i_change_threshold],
                yield_ratio=v[self.i_yield_ratio], min_step=v[self.i_rls_min_step])
        x_r = v[self.i_f_ref] / self.k_hat + self.x_e
        self.x_f = v[self.i_x_d] - x_r  # the command stays continuous through the switch
        self.v_f = 0.0
        self._k_env = None  # [N/m] the k̂ Eq. 10 used at the last sample
        self._reset_windows(time)

    def _reset_windows(self, time: float) -> None:
        self._window = [0.0, 0.0, 0]  # sums of x and f, and their count, over the identification period
        self._window_start = time
        self._stop = [0.0, 0, time]  # the stop rule's sum of f − f_r, count and window start
        self._restart = [0.0, 0, time]  # ... and the restart test's

    def _identify(self, time: float, x: float, force: float, f_ref: float) -> None:
        """Period means into the RLS; the stop rule and its restart."""
        v = self.values
        window = self._window
        window[0] += x
        window[1] += force
        window[2] += 1
        stop, restart = self._stop, self._restart
        for acc in (stop, restart):
            acc[0] += force - f_ref
            acc[1] += 1
        period = v[self.i_identification_period]
        if time - self._window_start >= period - 1e-12 and window[2]:
            x_mean, f_mean, n = window[0] / window[2], window[1] / window[2], window[2]
            window[:] = (0.0, 0.0, 0)  # (in place: no list per period)
            self._window_start = time
            if f_mean <= v[self.i_rls_min_force]:
                self.identifier.pause()
            elif self.identifying:
                position_noise = self.identifier.stiffness * v[self.i_encoder_resolution] / math.sqrt(12.0)
                self.identifier.update(x_mean, f_mean, math.hypot(self._sample_noise, position_noise) / math.sqrt(n))
                k = self.identifier.stiffness
                if k > 0:
                    self.k_hat = k
                    self.x_e = self.identifier.rest_position
        tolerance = abs(f_ref)
        if self.identifying and time - stop[2] >= v[self.i_stop_window] - 1e-12:
            if abs(stop[0] / stop[1]) <= v[self.i_stop_tolerance] * tolerance and (
                    self.identifier.normalised_error <= v[self.i_stop_convergence]):
                self.identifying = False  # the paper's stop rule: the force meets f_r, the model explains it
            stop[:] = (0.0, 0, time)
        if time - restart[2] >= v[self.i_restart_window] - 1e-12:
            if not self.identifying and abs(restart[0] / restart[1]) > v[self.i_restart_tolerance] * tolerance:
                self.identifying = True
                self.identifier.pause()  # no increment across the time it stood still
                stop[:] = (0.0, 0, time)
            restart[:] = (0.0, 0, time)

    def identified_cut_force(self, x: float, force: float) -> float:
        """The identified threshold of the environment model (the largest, once it has yielded on three
        updates: the cut, not the dent that precedes it), carried from the depth it was identified at to
        the blade's by the chord the edge engages (supervisor.chord: the cut runs over it); the running
        mean without identification."""
        if self.identifier is None:
            return super().identified_cut_force(x, force)
        identifier = self.identifier
        if identifier.yield_updates < 3:
            return math.nan
        depth = x - self.values[self.i_surface_at_contact]
        if not identifier.f_yield_max <= self._yield_max:  # a new largest threshold: where it was identified
            self._yield_max, self._yield_depth = identifier.f_yield_max, max(depth, CutForceEstimate.DENT_DEPTH)
        radius = self.outer_radius()
        return self._yield_max * chord(radius, max(depth, self._yield_depth)) / chord(radius, self._yield_depth)

    def force_law(self, time, dt, force):
        v = self.values
        f_ref, x = v[self.i_f_ref], v[self.i_x]
        rest_before, flowed = self.x_e, 0.0
        if self.identifier is not None:
            self._identify(time, x, force, f_ref)
            if self.identifying:
                self.x_e = self.identifier.propagate(x)  # the groove follows the blade between updates
            flowed, self.identifier.flow_advance = self.identifier.flow_advance, 0.0
        self._publish_estimates()
        # the stiffness the impedance works with, bounded (a wrong first estimate must not make the
        # reference position run away)
        k_env = min(max(self.k_hat, v[self.i_k_env_min]), v[self.i_k_env_max])
        # impedance filter, implicit Euler (unconditionally stable at any k̂)
        scale = k_env / v[self.i_k_env_initial] if v[self.i_schedule_gains] >= 0.5 else 1.0
        m, b, k = (scale * v[self.i_m_impedance], scale * v[self.i_b_impedance], scale * v[self.i_k_impedance])
        x_r = f_ref / k_env + self.x_e
        if self._k_env is not None and v[self.i_bumpless] >= 0.5:
            # a new estimate moves x_r at once: the filter takes that step over at its own pace — except
            # the rest position's advance by the flow rule, the groove the cut leaves, which Eq. 10 follows,
            # and a moving reference, which Eq. 10 feeds forward
            self.x_f -= f_ref / k_env - f_ref / self._k_env + (self.x_e - rest_before - flowed)
        self._k_env = k_env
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


GENERAL_FIXED = (("identify", 0.0), ("schedule_gains", 0.0))


@register_block("general_impedance")
class GeneralImpedance(ImpedanceController):
    """The paper's "general impedance": fixed k̂_env and x_e, fixed gains — no identification of any
    kind, whatever `identify` or `schedule_gains` are set to."""

    def start(self, time):
        for key, value in GENERAL_FIXED:
            self.values[self.index[key]] = value
        super().start(time)
