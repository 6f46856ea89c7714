"""Algebraic loops of FMUs at a communication point: the members' feed-through iterated together by
Newton's method on the torn connections until the exchange is consistent (as OMSimulator does), one
unknown safeguarded by a bracket (Brent's method) so that laws with kinks and jumps converge. The
master (:mod:`cosim.master`) owns the buffers; a :class:`LoopPlan` binds a loop to them."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.optimize import brentq

from .slaves import ComponentError

if TYPE_CHECKING:
    from .dependencies import AlgebraicLoop


class LoopPlan(NamedTuple):
    """An algebraic loop bound to the master's buffers: its members' feed-through plans in order,
    the signals of its torn connections (the unknowns) and preallocated Newton arrays."""

    loop: AlgebraicLoop
    members: list  # FeedthroughPlan tuples
    tear: np.ndarray  # signal indices of the torn connections' sources
    guess: np.ndarray  # the unknowns t
    value: np.ndarray  # G(t): what the loop gives back for them
    probe: np.ndarray  # G(t + h e_j)
    jacobian: np.ndarray  # dG/dt


# Newton on the torn values t of an algebraic loop: G(t) - t = 0, G one pass through the members.
LOOP_RTOL = 1e-10  # relative to max(|t|, |G(t)|) per unknown
LOOP_ATOL = 1e-14  # [unit of the unknown] for unknowns at zero
LOOP_MAX_ITERATIONS = 30
LOOP_PERTURBATION = 1e-7  # relative forward-difference step of the Jacobian
BRENT_MAX_ITERATIONS = 200  # of brentq on a bracket


class LoopSolver:
    """Solves the loops of one execution on its signal array (`execution.outputs`)."""

    def __init__(self, execution):
        self.execution = execution

    def _loop_pass(self, plan: LoopPlan, unknowns: np.ndarray, result: np.ndarray, time: float) -> None:
        """G: the torn values in, one pass through the members, what the loop gives back for them."""
        outputs = self.execution.outputs
        outputs.put(plan.tear, unknowns)
        for _, sources, inputs, evaluate, output_signals, output_buffer in plan.members:
            outputs.take(sources, out=inputs)
            evaluate(time)
            outputs.put(output_signals, output_buffer)
            if not np.isfinite(output_buffer).all():  # caught before the next member is handed it
                self.execution._raise_non_finite(self.execution._step_of(time), time)
        outputs.take(plan.tear, out=result)

    def _loop_residual(self, value: float, plan: LoopPlan, time: float) -> float:
        """r(t) = G(t) - t of a loop with one unknown; the members are left evaluated at t."""
        plan.guess[0] = value
        self._loop_pass(plan, plan.guess, plan.value, time)
        return float(plan.value[0]) - value

    def solve(self, plan: LoopPlan, time: float) -> None:
        """Newton iteration on r(t) = G(t) - t, the Jacobian by forward differences, starting from
        the values of the last communication point. One unknown (the usual tear): safeguarded by a
        bracket once r changes sign, so that a law with kinks or jumps (a contact yielding, a layer
        cut through) converges to its fixed point, or to the jump the fixed point sits on, to within
        LOOP_RTOL. The members are left evaluated at the solution."""
        t, g = plan.guess, plan.value
        self.execution.outputs.take(plan.tear, out=t)
        if len(t) == 1:
            self._solve_scalar_loop(plan, time)
            return
        probe, jacobian = plan.probe, plan.jacobian
        self._loop_pass(plan, t, g, time)
        for _ in range(LOOP_MAX_ITERATIONS):
            residual = g - t
            scale = np.maximum(np.abs(t), np.abs(g))
            if np.all(np.abs(residual) <= LOOP_RTOL * scale + LOOP_ATOL):
                return
            for j in range(len(t)):
                h = LOOP_PERTURBATION * max(scale[j], LOOP_ATOL)
                t[j] += h
                self._loop_pass(plan, t, probe, time)
                t[j] -= h
                jacobian[:, j] = (probe - g) / h
            try:
                step = np.linalg.solve(jacobian - np.eye(len(t)), -residual)
            except np.linalg.LinAlgError as exc:
                self._loop_failed(plan, time, float(np.max(np.abs(residual))), str(exc))
            t += step
            self._loop_pass(plan, t, g, time)
            if np.all(np.abs(step) <= LOOP_RTOL * scale + LOOP_ATOL):
                return
        self._loop_failed(plan, time, float(np.max(np.abs(g - t))))

    def _solve_scalar_loop(self, plan: LoopPlan, time: float) -> None:
        """Newton from the last value until r changes sign, then Brent's method on the bracket (a
        steep or kinked law — a play taken up over a fraction of a newton — defeats plain Newton)."""
        residual = self._loop_residual
        value = float(plan.guess[0])
        r = residual(value, plan, time)
        for _ in range(LOOP_MAX_ITERATIONS):
            scale = max(abs(value), abs(value + r))
            tolerance = LOOP_RTOL * scale + LOOP_ATOL
            if abs(r) <= tolerance:
                return
            h = LOOP_PERTURBATION * max(scale, LOOP_ATOL)
            r_probe = residual(value + h, plan, time)
            if (r_probe > 0) != (r > 0):
                low, high = value, value + h
            else:
                slope = (r_probe - r) / h
                candidate = value - r / slope if slope != 0 else value + r  # no slope: a substitution
                r_candidate = residual(candidate, plan, time)
                if (r_candidate > 0) == (r > 0) and abs(r_candidate) > 0.5 * abs(r) and slope != 0:
                    # the probe's slope came from across a kink (the contact law's, within h): Newton
                    # crawls; a substitution t <- G(t) is the step of the local slope G' ~ 0
                    substituted = value + r
                    r_substituted = residual(substituted, plan, time)
                    if (r_substituted > 0) != (r > 0) or abs(r_substituted) < abs(r_candidate):
                        candidate, r_candidate = substituted, r_substituted
                    else:
                        residual(candidate, plan, time)  # the members back at the Newton candidate
                if (r_candidate > 0) == (r > 0):
                    value, r = candidate, r_candidate
                    continue
                low, high = sorted((value, candidate))
            try:
                root = brentq(residual, low, high, args=(plan, time), xtol=LOOP_ATOL, rtol=LOOP_RTOL,
                              maxiter=BRENT_MAX_ITERATIONS)
            except ComponentError:  # a member's call failed inside brentq: its own error, not the loop's
                raise
            except (RuntimeError, ValueError) as exc:  # no convergence in maxiter, or a non-finite value
                self._loop_failed(plan, time, abs(r), str(exc))
            r = residual(root, plan, time)  # the members evaluated at the root
            if abs(r) > LOOP_RTOL * max(abs(root), abs(root + r)) + LOOP_ATOL:
                # brentq converged in t, not in r: the law jumps there (a layer cut through within the
                # bracket); accept the side of the jump with the smaller residual, within LOOP_RTOL in t
                if abs(residual(root * (1 + LOOP_RTOL) + LOOP_ATOL, plan, time)) >= abs(r):
                    residual(root, plan, time)
            return
        self._loop_failed(plan, time, abs(r))

    def _loop_failed(self, plan: LoopPlan, time: float, residual: float, reason: str = "") -> None:
        raise ComponentError(plan.loop.members[0], time, "an algebraic loop that did not converge",
                             f"{plan.loop}: {reason or f'{LOOP_MAX_ITERATIONS} Newton iterations'}, residual "
                             f"{residual:.3g} in the torn connections " + ", ".join(str(c) for c in plan.loop.tear))

