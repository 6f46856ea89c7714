"""The identification-based stop (cosim/wirestripper/supervisor.py) against an environment written out
here: a spring in series with a cut that runs at a threshold force — the cut's force per unit length over
the chord a straight edge engages at the blade's depth, 2 sqrt(2 R d - d^2), as on the cable — down to a
conductor that does not cut, under an ideal position servo. Its probes must find the groove exactly (the environment is the
linear spring the fit assumes), and its stop must follow from the residue bound it states."""

from __future__ import annotations

import pytest

import math

from cosim.wirestripper.supervisor import DONE, FORCE, POSITION, STOP, StopSupervisor

DT = 1e-3
K, CUT_PER_LENGTH, OUTER_RADIUS = 8e5, 3750.0, 11.6e-3   # N/m, N/m, m
SURFACE = 1.0e-3
SIGMA = 50e-6


def cut_force(x: float) -> float:
    """[N] the cut's force with the blade at x: per unit length over the chord at its depth."""
    depth = min(max(x - SURFACE, 0.0), OUTER_RADIUS)
    return CUT_PER_LENGTH * 2 * math.sqrt(2 * OUTER_RADIUS * depth - depth * depth)


class CutEnvironment:
    """Groove bottom g behind the blade: f = K (x − g) >= 0; past the cut's force the groove follows the
    blade (x − F_cut(x)/K), never deeper than the conductor at SURFACE + thickness (the strands do not cut)."""

    def __init__(self, thickness: float, stiffness: float = K):
        self.conductor = SURFACE + thickness
        self.groove = SURFACE
        self.k = stiffness

    def force(self, x: float) -> float:
        if self.k * (x - self.groove) > cut_force(x):
            self.groove = min(x - cut_force(x) / self.k, self.conductor)
        return max(self.k * (x - self.groove), 0.0)

    @property
    def residue(self) -> float:
        return self.conductor - self.groove


def operate(thickness_true: float, thickness_measured: float, cut_speed: float = 5e-3, stiffness: float = K,
            **options):
    """Run the supervisor on the environment until it stops: the blade advances at cut_speed while the
    force law runs (FORCE) and follows the position commands exactly (POSITION). Returns the supervisor,
    the environment, the force at the stop and the groove depths the probes saw (true, estimated)."""
    environment = CutEnvironment(thickness_true, stiffness)
    supervisor = StopSupervisor(SURFACE, thickness_measured, SIGMA, OUTER_RADIUS, **options)
    x, force, probes = SURFACE, 0.0, []
    for _ in range(200_000):
        force = environment.force(x)
        before = supervisor.probes
        command = supervisor.step(x, force)
        if supervisor.probes > before and supervisor.groove_depth == supervisor.groove_depth:
            probes.append((environment.groove - SURFACE, supervisor.groove_depth))
        if command.mode == STOP:
            return supervisor, environment, force, probes
        if command.mode == FORCE:
            x += cut_speed * DT
        else:
            assert command.mode == POSITION
            step = command.speed * DT
            x += max(-step, min(step, command.target - x))
    raise AssertionError("the supervisor never stopped")


def test_the_probe_finds_the_groove_of_a_linear_spring_exactly():
    supervisor, environment, _, probes = operate(3.3e-3 + 3 * SIGMA, 3.3e-3)
    assert len(probes) >= 2
    for true_depth, estimate in probes:
        assert estimate == pytest.approx(true_depth, abs=1e-9)
    assert supervisor.probe_stiffness == pytest.approx(K, rel=1e-9)
    assert supervisor._cut.per_chord == pytest.approx(CUT_PER_LENGTH, rel=1e-9)


@pytest.mark.parametrize("excess_sigmas", [2.5, 3.0])
def test_a_thicker_insulation_than_measured_stops_where_the_bound_says(excess_sigmas):
    """The bound ρ̂ + z σ reaches the target at the groove depth t_measured + z σ − target, so a cable
    thicker than that by δ keeps the residue target + δ — the tail the bound's z leaves (2.3 % at z = 2)."""
    measured = 3.3e-3
    supervisor, environment, _, _ = operate(measured + excess_sigmas * SIGMA, measured)
    assert supervisor.state == DONE and not supervisor.stopped_at_conductor
    assert supervisor.upper_bound <= supervisor.target + supervisor.place_tolerance
    expected = (excess_sigmas - supervisor.z) * SIGMA + supervisor.target
    assert environment.residue == pytest.approx(expected, abs=supervisor.place_tolerance + 0.2e-6)


@pytest.mark.parametrize("shortfall_sigmas", [-1.5, 0.0])
def test_a_thinner_insulation_ends_at_the_conductor(shortfall_sigmas):
    """Within the bound the cut goes through: the blade meets the strands, the force climbs past the
    identified cut force at the blade's depth by the margin, and the supervisor stops there — residue zero,
    the force at the stop no more than one sample's climb above (1 + margin) F̂_cut."""
    measured = 3.3e-3
    supervisor, environment, force, _ = operate(measured + shortfall_sigmas * SIGMA, measured)
    assert supervisor.stopped_at_conductor and environment.residue == 0.0
    limit = (1 + supervisor.conductor_margin) * cut_force(environment.conductor + force / K)
    assert limit < force <= limit + K * supervisor.place_speed * DT + 1e-9


def test_an_insulation_just_thicker_than_measured_ends_at_the_conductor_by_its_probes():
    """A cable 1 sigma thicker than measured: the bound is met only past the strands, so the blade is placed
    onto them; its lead there (F_cut / K, 78 um on the chord's 62 N) keeps the force below the detection's
    margin, and the probes find the groove at the conductor itself until MAX_PROBES: residue zero."""
    measured = 3.3e-3
    supervisor, environment, _, probes = operate(measured + SIGMA, measured)
    assert supervisor.state == DONE and environment.residue == 0.0
    assert supervisor.probes == supervisor.MAX_PROBES
    assert probes[-1][1] == pytest.approx(measured + SIGMA, abs=1e-9)


def test_a_conductor_before_the_first_checkpoint_stops_the_force_law():
    """An insulation far thinner than measured: the strands are met while the force law still cuts."""
    supervisor, environment, force, probes = operate(2.0e-3, 3.3e-3)
    assert supervisor.stopped_at_conductor and not probes and environment.residue == 0.0
    assert force > (1 + supervisor.conductor_margin) * cut_force(environment.conductor)


def test_a_stiff_layer_is_probed_again_slower_until_the_fit_has_its_samples():
    """At 5e7 N/m the reload from 0.3 to 0.8 F_cut spans ~0.6 um: one sample at 0.5 mm/s. The supervisor
    halves the probe speed until the reload gives the fit its four samples, and the fit is exact."""
    supervisor, environment, _, probes = operate(3.3e-3 + 3 * SIGMA, 3.3e-3, stiffness=5e7)
    reload = (supervisor.probe_high - supervisor.probe_low) * supervisor.cut_force / 5e7   # [m] the reload's span
    samples = supervisor.MIN_PROBE_SAMPLES
    assert supervisor.probes >= 2 and not supervisor.inconclusive
    # halved until the reload holds the fit's samples, and no further
    assert supervisor.probe_speed * DT * samples <= reload < 2 * supervisor.probe_speed * DT * (samples + 1)
    for true_depth, estimate in probes:
        assert estimate == pytest.approx(true_depth, abs=1e-9)


def test_no_fit_at_all_places_the_blade_blind_at_the_bound():
    """A reload that never yields four samples (a rigid layer): after MAX_PROBES the blade is placed
    where the bound would be met, the groove taken to be at the blade, and the supervisor stops there."""
    measured = 3.3e-3
    supervisor, environment, _, _ = operate(measured + 4 * SIGMA, measured, stiffness=1e12)
    assert supervisor.inconclusive and supervisor.state == DONE
    depth = environment.groove - SURFACE
    assert depth == pytest.approx(measured + supervisor.z * SIGMA - supervisor.target, abs=0.2e-6)
