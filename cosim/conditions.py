"""Conditions of condition-triggered events: ``when = "mass.x < 0 and abs(spring.f) > 30"``.

A condition is a Python-syntax expression over the scenario's variables (``component.variable``),
the time ``time`` [s], numbers, arithmetic (+ − * / and unary −), comparisons (< <= > >= == !=,
chained), ``and`` / ``or`` / ``not`` and the functions ``abs``, ``min`` and ``max``; nothing else
is accepted (no attribute access beyond the reference, no calls beyond those three, no names but
``time``), and the whole must be a comparison or a logical combination of comparisons. It is
evaluated in numpy arithmetic: a division by zero gives inf or nan, and any comparison with nan is
false (a value not yet defined holds no condition). :func:`parse` checks the text and lists its references; :meth:`Condition.bind` compiles
it once into a function of the master's staging row (the recorded values), so that checking it at a
macro-step boundary costs one call.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

FUNCTIONS = {"abs": abs, "min": min, "max": max}
_ALLOWED = (ast.Expression, ast.BoolOp, ast.And, ast.Or, ast.UnaryOp, ast.Not, ast.USub, ast.UAdd, ast.BinOp,
            ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Compare, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq,
            ast.Constant, ast.Load)


class ConditionError(ValueError):
    """The text is not a condition this module accepts; the message says what is wrong."""


@dataclass(frozen=True)
class Condition:
    text: str
    references: tuple[str, ...]  # 'component.variable', in order of appearance, without repeats
    tree: ast.Expression

    def bind(self, column: dict[str, int], values) -> Callable[[float], bool]:
        """The condition as a function of time, reading reference r from values[column[r]]."""

        class Substitute(ast.NodeTransformer):
            def visit_Attribute(self, node):
                return ast.copy_location(ast.Subscript(
                    value=ast.Name("_values", ast.Load()), slice=ast.Constant(column[_reference(node)]),
                    ctx=ast.Load()), node)

        tree = ast.fix_missing_locations(Substitute().visit(ast.parse(self.text, mode="eval")))
        function_tree = ast.Expression(ast.Lambda(
            args=ast.arguments(posonlyargs=[], args=[ast.arg("time")], kwonlyargs=[], kw_defaults=[], defaults=[]),
            body=tree.body))
        code = compile(ast.fix_missing_locations(function_tree), f"<when {self.text!r}>", "eval")
        function = eval(code, {"__builtins__": {}, "_values": values, **FUNCTIONS})  # noqa: S307 - checked tree

        def holds(time: float) -> bool:
            # numpy arithmetic: a division by zero gives inf or nan, and a comparison with nan is false
            with np.errstate(all="ignore"):
                return bool(function(np.float64(time)))

        return holds


def _reference(node: ast.Attribute) -> str:
    if isinstance(node.value, ast.Name) and isinstance(node.value.ctx, ast.Load):
        return f"{node.value.id}.{node.attr}"
    raise ConditionError(f"'{ast.unparse(node)}' is not a 'component.variable' reference")


MAX_LENGTH = 1000  # characters: a condition is a line, not a program (and the parser's recursion is bounded)
MAX_DEPTH = 60  # levels of the syntax tree (compiling it recurses once per level)
ARGUMENTS = {"abs": (1, 1), "min": (2, 99), "max": (2, 99)}
TRUTH = (ast.Compare, ast.BoolOp)  # what a condition's top level must be (or `not` of one)


def parse(text) -> Condition:
    """Check `text` and return its Condition; ConditionError says what is not accepted."""
    if not isinstance(text, str) or not text.strip():
        raise ConditionError(f"expected an expression such as \"mass.x < 0\", got {text!r}")
    if len(text) > MAX_LENGTH:
        raise ConditionError(f"a condition of {len(text)} characters: at most {MAX_LENGTH}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ConditionError(f"not an expression: {exc.msg} in {text!r}") from None
    except (RecursionError, MemoryError):
        raise ConditionError(f"an expression nested too deeply: {text[:60]!r}...") from None
    depth, stack = 0, [(tree, 1)]
    while stack:  # iterative: the tree may be deeper than the recursion a visitor would need
        node, level = stack.pop()
        depth = max(depth, level)
        stack.extend((child, level + 1) for child in ast.iter_child_nodes(node))
    if depth > MAX_DEPTH:
        raise ConditionError(f"an expression nested {depth} deep: at most {MAX_DEPTH}")
    top = tree.body
    while isinstance(top, ast.UnaryOp) and isinstance(top.op, ast.Not):
        top = top.operand
    if not isinstance(top, TRUTH):
        raise ConditionError(f"{text!r} is a value, not a condition: compare it (e.g. '{text.strip()} > 0')")
    references: list[str] = []
    # names that are part of a reference or a call are checked there
    inner = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    called = {id(node.func) for node in ast.walk(tree) if isinstance(node, ast.Call)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            ref = _reference(node)
            if ref not in references:
                references.append(ref)
        elif isinstance(node, ast.Name):
            if id(node) in inner or id(node) in called:
                continue
            if node.id in FUNCTIONS:
                raise ConditionError(f"{node.id} is a function: call it, in {text!r}")
            if node.id != "time":
                raise ConditionError(f"unknown name '{node.id}' in {text!r}: write variables as "
                                     "'component.variable'; the only plain name is 'time'")
        elif isinstance(node, ast.Call):
            if not (isinstance(node.func, ast.Name) and node.func.id in FUNCTIONS) or node.keywords:
                raise ConditionError(f"'{ast.unparse(node)}': the only functions are abs, min and max")
            low, high = ARGUMENTS[node.func.id]
            if not low <= len(node.args) <= high or any(isinstance(a, ast.Starred) for a in node.args):
                wanted = "one argument" if high == 1 else "two or more arguments"
                raise ConditionError(f"'{ast.unparse(node)}': {node.func.id} takes {wanted}")
        elif isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise ConditionError(f"'{ast.unparse(node)}' is not a number")
            try:
                finite = math.isfinite(float(node.value))  # 1e999 reads as inf
            except OverflowError:  # an integer beyond float64
                finite = False
            if not finite:
                raise ConditionError(f"{ast.unparse(node)} in {text!r} is not a finite float64 number")
        elif not isinstance(node, _ALLOWED):
            raise ConditionError(f"'{ast.unparse(node)}' is not allowed in a condition (comparisons, arithmetic, "
                                 "and/or/not, abs/min/max over variables, numbers and time)")
    return Condition(text.strip(), tuple(references), tree)


def locate_problems(components, delay: float, extrapolation: int) -> list[str]:
    """Why a condition cannot be located inside a macro step (empty: it can). Locating rolls every
    component back to the step's start and steps it again with shorter steps: each must save and
    restore its state and take any step (ComponentSpecs `components`)."""
    why = []
    for comp in components:
        if comp.kind != "fmu":
            why.append(f"{comp.name} is a Python block (its state cannot be rolled back)")
        elif not comp.model.can_get_and_set_state:
            why.append(f"{comp.name} cannot save and restore its state (canGetAndSetFMUstate is false)")
        elif not comp.model.can_handle_variable_step:
            why.append(f"{comp.name} takes only its fixed step (canHandleVariableCommunicationStepSize is false)")
        elif comp.step_multiple != 1:
            why.append(f"{comp.name} steps at a multiple of the macro step")
    if delay:
        why.append("a located event has no delay")
    if extrapolation:
        why.append("the steps taken again hold their inputs: no extrapolation")
    return why
