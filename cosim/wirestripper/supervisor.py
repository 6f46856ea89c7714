"""The identification-based stop: a supervisor any force controller can run instead of the depth stop.

The depth stop holds the feed where the *blade* reaches the measured insulation thickness less a
margin. That is two errors at once: the thickness measurement's (σ, the cable standards' eccentricity
and conductor tolerances: :func:`cosim.wirestripper.study.thickness_measurement_std`), and the blade's
lead over the groove it cuts — the elastic indentation and the drive's deflection under the cut
force, F_cut/k, some 25 µm on the nominal cable, which the depth stop counts as cut.

The supervisor identifies the groove instead, and stops on a condition over its estimate of the
residue (the insulation left under the blade):

1. **cut** with the controller's own force law to a conservative depth, the measured thickness less
   ``confidence_z`` σ and the residue target (surely not through), while estimating the force the
   cut runs at, F̂_cut (the running mean of the force while the blade advances, past the dent);
2. **probe**: unload below F_cut (to ``probe_low`` F̂_cut, 0.3 by default: the cut freezes, the
   contact is elastic) and reload at ``probe_speed`` to ``probe_high`` F̂_cut (0.8), fitting f = k (x − x_g) by least squares
   over the reload — the local stiffness k and the groove bottom x_g;
3. **estimate** the residue ρ̂ = t_measured − (x_g − surface) and its upper bound ρ̂ + z σ;
4. if the bound is within ``residue_target``: **done** (the feed holds, the strip may begin); else
   **place** the blade by position (at ``place_speed``) where the groove will reach the depth that
   brings the bound to the target — the groove depth wanted plus F̂_cut/k, the blade's lead while it
   cuts — and probe again (3 → 2).

At any time a force above (1 + ``conductor_margin``) F̂_cut means the blade no longer cuts: it is on
the strands (the insulation was thinner than the bound assumed); the cut is through, and done. With
the cable standards' σ (168 µm) the bound is met only some 300 µm past the measured thickness, deeper
than any cable of the population is thick beyond its measurement at 2 σ: then the stop is, in effect,
always the strands. Without a measured thickness (0) there is no bound, and the cut goes on to the
strands too. The options ``probe_low``, ``probe_high`` and ``place_tolerance`` are the constructor's. A probe
whose reload gives too few samples for a fit (a stiff layer near the strands) is repeated at half
the speed; after ``MAX_PROBES`` without a fit the blade is placed blind where the bound would be
met, taking the groove to be where the blade is (it lags the blade, so the cut goes deeper).

Everything here is identification on the controller's own measurements (encoder position, load cell);
the supervisor knows the measured thickness and its σ, nothing of the plant.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

CUT, UNLOAD, PROBE, PLACE, DONE = 1.0, 2.0, 3.0, 4.0, 5.0
FORCE, POSITION, STOP = "force", "position", "stop"


class Command(NamedTuple):
    """What the controller does this sample: run its force law, track a position, or stop."""

    mode: str  # FORCE, POSITION or STOP
    target: float = math.nan  # [m] POSITION: where the command moves to
    speed: float = math.nan  # [m/s] ... at most this fast


RUN_FORCE_LAW, STOP_FEED = Command(FORCE), Command(STOP)  # the two without arguments: built once


def chord(outer_radius: float, depth: float) -> float:
    """[m] the chord a straight edge engages on a circle of `outer_radius` at `depth` below it."""
    depth = min(max(depth, 0.0), outer_radius)
    return 2.0 * math.sqrt(2.0 * outer_radius * depth - depth * depth)


class CutForceEstimate:
    """F̂_cut [N]: the force the cut runs at. A straight edge cuts over the chord it engages, which grows
    with the depth (2 sqrt(2 R d − d²) on the cable's outer radius R, as the stripper's clamp measures
    it), so what is estimated is the cut's force per unit chord — the running mean of force / chord
    while the blade advances past the wedge's dent (the cut runs at the material's force, whatever the
    controller), the mean of the first `memory` such samples, then an exponential average over that
    many — and :attr:`value` is that times the chord at the blade's last depth."""

    DENT_DEPTH = 150e-6  # [m] past the dent (p_cut ~ 50-150 um) the force is the cut's
    MIN_SAMPLES = 3

    def __init__(self, surface: float, outer_radius: float, memory: int = 200):
        self.surface, self.outer_radius, self.memory = surface, outer_radius, memory
        self.per_chord = math.nan  # [N/m]
        self.samples = 0
        self._last_x = None
        self._depth = 0.0

    def update(self, x: float, force: float) -> float:
        self._depth = x - self.surface
        if self._last_x is not None and x > self._last_x and self._depth > self.DENT_DEPTH:
            self.samples += 1
            ratio = force / chord(self.outer_radius, self._depth)
            self.per_chord = ratio if self.samples == 1 else self.per_chord + (ratio - self.per_chord) / min(
                self.samples, self.memory)
        self._last_x = x
        return self.value

    def at(self, x: float) -> float:
        """[N] the cut's force with the blade at x."""
        return self.per_chord * chord(self.outer_radius, x - self.surface)

    def hold_at(self, x: float) -> None:
        """:attr:`value` from now on the cut's force at x (a probe's thresholds stay put while it moves)."""
        self._depth = x - self.surface

    @property
    def value(self) -> float:
        """[N] the cut's force at the blade's last depth (nan until known)."""
        return self.per_chord * chord(self.outer_radius, self._depth) if self.samples else math.nan

    @property
    def known(self) -> bool:
        return self.samples >= self.MIN_SAMPLES


class StopSupervisor:
    """The state machine of the module docstring; :meth:`step` once per control sample."""

    MIN_PROBE_SAMPLES = 4  # a line through fewer reload samples is not a fit
    MAX_PROBES = 6

    def __init__(self, surface: float, thickness: float, uncertainty: float, outer_radius: float, *, target: float = 25e-6,
                 z: float = 2.0, probe_low: float = 0.3, probe_high: float = 0.8, probe_speed: float = 0.5e-3,
                 place_speed: float = 1e-3, conductor_margin: float = 0.5, place_tolerance: float = 2e-6):
        self.surface, self.thickness, self.uncertainty = surface, thickness, uncertainty
        self.target, self.z = target, z
        self.probe_low, self.probe_high = probe_low, probe_high
        self.probe_speed, self.place_speed = probe_speed, place_speed
        self.conductor_margin, self.place_tolerance = conductor_margin, place_tolerance
        self.state = CUT
        # [m] blade position of the first probe; no measured thickness (0): no bound to reach, the cut
        # goes on to the strands
        self.checkpoint = surface + max(thickness - z * uncertainty - target, 0.0) if thickness > 0 else math.inf
        self.inconclusive = False  # MAX_PROBES probes without a fit: placed blind at the bound
        self._cut = CutForceEstimate(surface, outer_radius)
        self.residue_estimate = math.nan  # ρ̂ [m]
        self.groove_depth = math.nan  # x_g − surface [m]
        self.probe_stiffness = math.nan  # k [N/m]
        self.probes = 0
        self.stopped_at_conductor = False
        self._xs: list[float] = []
        self._fs: list[float] = []
        self._place_target = math.nan

    @property
    def cut_force(self) -> float:
        """F̂_cut [N] (nan until the cut has run past the dent)."""
        return self._cut.value

    @property
    def upper_bound(self) -> float:
        """ρ̂ + z σ [m]: the residue is below this with the confidence z stands for."""
        return self.residue_estimate + self.z * self.uncertainty

    def step(self, x: float, force: float) -> Command:
        """One sample: x the measured blade position [m], force the measured force [N]."""
        if self.state == DONE:
            return STOP_FEED
        if self._cut.known and force > (1.0 + self.conductor_margin) * self._cut.at(x):
            # a material that cuts at F̂_cut cannot carry this: the strands
            self.state, self.stopped_at_conductor, self.residue_estimate = DONE, True, 0.0
            return STOP_FEED
        if self.state == CUT:
            self._cut.update(x, force)  # while the force law cuts (not while probing or placing)
            if x < self.checkpoint or not self._cut.known:
                return RUN_FORCE_LAW
            self.state = UNLOAD
        if self.state == PLACE:
            if x < self._place_target - 0.1e-6:
                return Command(POSITION, self._place_target, self.place_speed)
            if self.inconclusive:  # the blind placement is the last word
                self.state = DONE
                return STOP_FEED
            self._cut.hold_at(x)  # the next probe's cut force: at the depth the blade was placed to
            self.state = UNLOAD
        if self.state == UNLOAD:
            if force > self.probe_low * self.cut_force:
                return Command(POSITION, -math.inf, self.probe_speed)
            self.state, self._xs, self._fs = PROBE, [], []
        # PROBE: reload elastically, below the cut force, recording the line f = k (x − x_g)
        if force < self.probe_high * self.cut_force:
            if force >= self.probe_low * self.cut_force:
                self._xs.append(x)
                self._fs.append(force)
            return Command(POSITION, math.inf, self.probe_speed)
        return self._evaluate_probe(x)

    def _evaluate_probe(self, x: float) -> Command:
        self.probes += 1
        fitted = False
        if len(self._xs) >= self.MIN_PROBE_SAMPLES:
            slope, intercept = np.polyfit(np.array(self._xs), np.array(self._fs), 1)
            if slope > 0:  # only a fit of this probe updates the estimates: never a stale one
                fitted = True
                self.probe_stiffness = float(slope)
                self.groove_depth = float(-intercept / slope) - self.surface
                self.residue_estimate = self.thickness - self.groove_depth
        if not fitted:
            if self.probes < self.MAX_PROBES:
                # too few samples on the reload (a stiff layer near the strands): probe again, slower
                self.probe_speed *= 0.5
                self.state = UNLOAD
                return Command(POSITION, -math.inf, self.probe_speed)
            # no fit at all: place the blade blind where the bound would be met, the groove taken to be
            # where the blade is (it lags the blade: the cut goes deeper, not shallower), and stop there
            self.inconclusive = True
            self._place_target = self.surface + self.thickness + self.z * self.uncertainty - self.target
            self.state = PLACE
            return Command(POSITION, self._place_target, self.place_speed)
        if self.upper_bound <= self.target + self.place_tolerance or self.probes >= self.MAX_PROBES:
            self.state = DONE
            return STOP_FEED
        wanted = self.groove_depth + (self.upper_bound - self.target)
        self._place_target = self.surface + wanted + self.cut_force / self.probe_stiffness
        self.state = PLACE
        return Command(POSITION, self._place_target, self.place_speed)
