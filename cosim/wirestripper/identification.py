"""Online identification of a cutting environment by recursive least squares (paper Eq. 4–8, 13).

**The environment model.** A cable under a blade is not a spring: it is elastic until the force
reaches the level at which the material gives way — the cut runs, or the wedge dents the layer
plastically — and then its rest position moves with the blade. The model is the rate-independent
member of the Maxwell family: a spring k_env in series with a threshold element (a slider, the limit
of a threshold dashpot whose viscosity goes to zero; Jenkin's element),

    f = k_env (x − x_e)         while f < f_yield, or the blade stands or retracts (elastic)
    f = f_yield,  x_e = x − f_yield / k_env   while the blade advances at the threshold (yield)

with three identified quantities: the stiffness k_env [N/m], the rest position x_e [m] (the surface,
later the groove bottom) and the threshold f_yield [N] (the cut force, or the dent's flow force).

**The regressions.** Each update takes the means of x and f over one identification period (the
paper's "average value within the sampling period"); three scalar recursive least-squares estimates
share one forgetting factor:

- a period in which the blade advanced by at least `min_step` where the model says it yields — the
  spring would carry more than f̂_yield — or where the force rose by less than `yield_ratio` of the
  spring's k̂ Δx (the first cut, or a threshold identified too high; on `yield_confirm` consecutive
  periods, the first of which updates nothing) is a *yield* sample: it updates f̂_yield (regressor 1),
  and the rest position follows the model's flow rule x̂_e = max(x̂_e, x − f̂_yield/k̂) (it never
  recedes: a cut does not heal). An advance is judged only where the spring's rise k̂ Δx stands
  2 `yield_margin` noise standard deviations clear of the noise — decided from x and k̂, not from the
  noisy rise itself: a choice by the noisy force would bias the regressions (measured: k̂ 8 % high on
  a dithered spring under 0.5 N of noise);
- every other period is *elastic*: the stiffness from the increments, Δf = k Δx (regressor Δx), but
  only from increments that are a spring's — the blade retreating by `min_step` (unloading is
  elastic), a judged advance with the force rising by more than `yield_ratio` k̂ Δx, or, before the
  environment has ever yielded, any advance: a blade at rest says nothing of the slope, and once the
  material cuts an advance too small to judge could be the cut going on, which would drag k̂ toward
  zero — and
  the rest position from x − f/k̂ = x_e (regressor 1: a recursive mean with forgetting, afresh after
  each yield; not from the period in which the force jumped at a blade at rest, which a change of
  stiffness explains as well).

So a cut that advances at constant force never drags k̂ toward zero (the fault of a pure-spring
regressor), and Eq. 10 uses the identified x̂_e, a mean over many periods, not the instantaneous
x − f/k̂ (with which Eq. 10 would collapse into plain force-error feedback).

**Forgetting, driven by the error's variance** (after Fortescue, Kershenbaum & Ydstie 1981): the
a-priori prediction error e of each update, normalised by its standard deviation — that of a
period-mean force (the sensor's noise and resolution over the samples averaged), widened by the
estimates' own uncertainty, σ²(1 + φᵀPφ) as in any RLS — enters a short running mean
r ≈ E[e²/σ²]; the forgetting factor is λ = clip(1 − r/N0, λ_min, λ_max), N0 = `memory` updates.
While the model explains the data to the noise (r ≈ 1) λ ≈ 1 − 1/N0 (0.999 for N0 = 1000), however
large the noise; an error far above the noise (a stiffness jump, the conductor) drops λ at once, and
one above `change_threshold` σ reopens the covariance. The covariance is bounded by its initial value
(no wind-up while a regressor carries no new information).
"""

from __future__ import annotations

import math

import numpy as np

ELASTIC, YIELD = 1, 2


class ScalarRLS:
    """θ̂ of y = θ φ by recursive least squares with a given forgetting factor, the covariance
    bounded by its initial value (no wind-up while φ carries nothing new)."""

    def __init__(self, theta: float, p_initial: float):
        self.theta, self.P, self.p_initial = float(theta), float(p_initial), float(p_initial)

    def update(self, y: float, phi: float, lam: float) -> float:
        """One step; returns the prediction error y − θ̂ φ before it."""
        error = y - self.theta * phi
        gain = self.P * phi / (lam + phi * self.P * phi)
        self.theta += gain * error
        self.P = min((self.P - gain * phi * self.P) / lam, self.p_initial)
        return error

    def reopen(self) -> None:
        self.P = self.p_initial


class EnvironmentIdentifier:
    """RLS identification of the spring-with-threshold environment (module docstring)."""

    def __init__(self, k_initial: float, rest_position: float, *, p_stiffness: float = 1e12, p_rest: float = 1e6,
                 p_yield: float = 1e4, memory: float = 1000.0, forgetting_min: float = 0.9,
                 forgetting_max: float = 0.9995, change_threshold: float = 10.0, yield_ratio: float = 0.3,
                 min_step: float = 0.5e-6, yield_margin: float = 3.0, yield_confirm: int = 2,
                 error_smoothing: float = 0.2):
        self.memory, self.forgetting_min, self.forgetting_max = memory, forgetting_min, forgetting_max
        self.change_threshold, self.yield_ratio, self.min_step = change_threshold, yield_ratio, min_step
        self.error_smoothing, self.yield_margin, self.yield_confirm = error_smoothing, yield_margin, yield_confirm
        self._surprises = 0  # consecutive advancing periods far below the spring
        self._last_ratio = 0.0  # e²/σ² of the last update
        self.flow_advance = 0.0  # [m] how far the flow rule moved the rest position (the user resets it)
        self._stiffness = ScalarRLS(k_initial, p_stiffness)  # [N/m]
        self._rest = ScalarRLS(rest_position, p_rest)  # [m]
        self._yield = ScalarRLS(math.nan, p_yield)  # [N]; nan until the environment has been seen to yield
        self.f_yield_max = math.nan  # [N] the largest threshold identified
        self.yield_updates = 0
        self.lam = forgetting_max
        self.normalised_error = 1.0  # r, the running mean of e²/σ²
        self.last_error = 0.0  # [N] the force prediction error of the last update
        self.regime = 0
        self._last_x = self._last_f = None

    @property
    def stiffness(self) -> float:
        """k̂_env [N/m]."""
        return self._stiffness.theta

    @property
    def rest_position(self) -> float:
        """x̂_e [m]."""
        return self._rest.theta

    @property
    def f_yield(self) -> float:
        """f̂_yield [N]; nan until a yield sample."""
        return self._yield.theta

    def predict(self, x: float) -> float:
        """The force [N] the elastic model gives at blade position x [m] (no threshold)."""
        return self.stiffness * max(x - self.rest_position, 0.0)

    def update(self, x: float, force: float, sigma: float) -> int:
        """One update with the period means x [m] and force [N]; sigma [N] the standard deviation of
        the mean force's noise. Returns the regime (ELASTIC or YIELD)."""
        k_hat = self.stiffness
        first = self._last_x is None
        advance = 0.0 if first else x - self._last_x
        rise = 0.0 if first else force - self._last_f
        self._last_x, self._last_f = x, force
        lam = self.lam
        predicted = self.predict(x)  # the elastic model's force, from x and the estimates only
        error = force - predicted
        # the a-priori errors' standard deviations: the noise, widened by the estimates' own uncertainty
        # (their P times their regressions' noise: 2σ² for a force increment, σ²/k̂² for the rest
        # position), so that r ≈ 1 while the model is right, however uncertain the estimates
        deflection = x - self.rest_position
        rise_sigma = sigma * math.sqrt(2.0)  # the noise of a force increment (the classification's yardstick)
        sigma = sigma * math.sqrt(1.0 + 2.0 * self._stiffness.P * deflection * deflection + self._rest.P)
        # the regime from the model where it can say (the spring would carry more than the threshold),
        # else from the increment far below the spring's (the first cut; a threshold identified too high):
        # a choice by the noisy force within its noise would bias the regressions
        advancing = advance >= self.min_step
        # at the threshold: where the spring would carry more than f̂_yield, unless the force rose like
        # the spring's (then the material carries more: a stiffer one, or a threshold identified too low)
        # an advance tells a spring from a cut only where the spring's rise stands well clear of the
        # noise (decided from x and k̂, not from the noisy rise itself, which would select the noise)
        informative = advancing and k_hat * advance >= 2.0 * self.yield_margin * rise_sigma
        elastic_rise = informative and rise >= self.yield_ratio * k_hat * advance
        at_threshold = not math.isnan(self.f_yield) and predicted >= self.f_yield and not elastic_rise
        surprise = informative and rise < self.yield_ratio * k_hat * advance
        self._surprises = self._surprises + 1 if surprise else 0
        if surprise and not at_threshold and self._surprises < self.yield_confirm:
            # one period far below the spring: a cut beginning, or an outlier; wait for the next
            self.regime = 0
            self._forget(error, sigma)
            return self.regime
        if advancing and (at_threshold or surprise):
            self.regime = YIELD
            if math.isnan(self._yield.theta):
                self._yield.theta, error = force, 0.0
            else:
                error = self._yield.update(force, 1.0, lam)
            self.yield_updates += 1
            self.f_yield_max = self.f_yield if math.isnan(self.f_yield_max) else max(self.f_yield_max, self.f_yield)
            # the flow rule: the rest position moves with the blade, never back; the elastic samples
            # that follow average afresh (the old ones describe a surface that is gone)
            flowed = max(self._rest.theta, x - self.f_yield / k_hat) if k_hat > 0 else self._rest.theta
            self.flow_advance += flowed - self._rest.theta
            self._rest.theta = flowed
            self._rest.reopen()
        else:
            self.regime = ELASTIC
            # the stiffness from an increment that is clearly a spring's: the blade retreating (unloading
            # is elastic), or advancing with the force rising like a spring. A blade at rest says nothing
            # of the slope, and an advance with the force rising less is ambiguous — a cut beginning, or
            # ending, within the period — and would drag k̂ toward zero
            # (before the environment has been seen to yield, a small advance is a spring's as well:
            # nothing has cut yet, and the increment, taken whatever its rise, selects no noise)
            unjudged_spring = advancing and not informative and math.isnan(self.f_yield)
            if advance <= -self.min_step or elastic_rise or unjudged_spring:
                self._stiffness.update(rise, advance, lam)
            # the rest position from x − f/k̂; not from a force that has just jumped at a blade at rest,
            # which a change of stiffness explains as well as a moved surface (the stiffness comes with
            # the motion that follows; an error that persists at rest is the rest position's)
            ambiguous = (abs(advance) < self.min_step and abs(error) > self.change_threshold * sigma
                         and self._last_ratio <= self.change_threshold ** 2)
            if self._stiffness.theta > 0 and not ambiguous:
                self._rest.update(x - force / self._stiffness.theta, 1.0, lam)
        self._forget(error, sigma)
        return self.regime

    def propagate(self, x: float) -> float:
        """The model's state between updates: where the spring would carry more than f̂_yield, the rest
        position follows the blade (the flow rule, sample by sample). Returns x̂_e [m]."""
        k, threshold = self.stiffness, self.f_yield
        if k > 0 and threshold == threshold and k * (x - self._rest.theta) > threshold:
            self.flow_advance += x - threshold / k - self._rest.theta
            self._rest.theta = x - threshold / k
        return self._rest.theta

    def pause(self) -> None:
        """The data stop (contact lost, force below the identification's minimum): the next update
        starts afresh, without an increment across the gap."""
        self._last_x = self._last_f = None
        self._surprises = 0

    def _forget(self, error: float, sigma: float) -> None:
        ratio = (error / sigma) ** 2 if sigma > 0 else 0.0
        self.last_error, self._last_ratio = error, ratio
        self.normalised_error += self.error_smoothing * (ratio - self.normalised_error)
        self.lam = min(max(1.0 - self.normalised_error / self.memory, self.forgetting_min), self.forgetting_max)
        if ratio > self.change_threshold ** 2:  # far beyond the noise: the environment changed
            # (the stiffness and the threshold; the rest position moves with the flow rule and its
            # mean, never by a jump a stale stiffness would make)
            for estimate in (self._stiffness, self._yield):
                estimate.reopen()
