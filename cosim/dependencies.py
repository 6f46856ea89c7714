"""The dependency graph of a system: which components feed their inputs through to outputs, in
which order they are evaluated at a communication point and stepped by Gauss-Seidel, and the
algebraic loops among them (their members, the connections torn to iterate them).

Read by the system structure (:mod:`cosim.structure`) once, before any instance exists; the master
(:mod:`cosim.master`) steps in the orders found here and iterates the loops.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # only as annotations: the master imports nothing from here
    from .system import Connection
    from .slaves import Component


@dataclass(frozen=True)
class AlgebraicLoop:
    """FMUs whose direct feed-through closes a cycle (a compliance on one side, a contact on the
    other): solved at every communication point by Newton iteration on the values of the torn
    connections, as OMSimulator does; no Python block may be part of one (a block samples once)."""

    members: tuple[str, ...]  # evaluation order; the first takes the torn inputs
    tear: tuple[Connection, ...]  # the connections into the first member from inside the loop
    cycle: str  # "a.y -> b.u -> ...": for messages

    def __str__(self):
        return self.cycle


def _variable_graph(components, connections) -> dict[str, list[str]]:
    """Connection edges and, inside a component, input -> output feed-through edges."""
    edges: dict[str, list[str]] = {}
    for conn in connections:
        edges.setdefault(f"{conn.source}.{conn.source_var}", []).append(f"{conn.target}.{conn.target_var}")
    for comp in components:
        for out, ins in comp.feedthrough.items():
            for inp in ins:
                edges.setdefault(f"{comp.name}.{inp}", []).append(f"{comp.name}.{out}")
    return edges


def _strongly_connected(edges: dict[str, list[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one node (or a self-edge), each in
    the order its nodes were first reached; deterministic for a given insertion order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in edges.get(node, ()):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            members = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                members.append(top)
                if top == node:
                    break
            if len(members) > 1 or node in edges.get(node, ()):
                found.append(sorted(members, key=index.get))

    for node in list(edges):
        if node not in index:
            visit(node)
    return found


def feedthrough_plan(components: list[Component], connections: list[Connection]) -> tuple[list[str], list[AlgebraicLoop]]:
    """The components evaluated at communication points (outputs that depend directly on inputs,
    and sampled Python blocks) in the order their inputs become known, and the algebraic loops
    among them (each loop's members consecutive in that order).

    Raises ValueError naming the cycle when a loop runs through a Python block, or when a loop
    stays cyclic after tearing the inputs of its first member (nested loops)."""
    by_name = {c.name: c for c in components}
    edges = _variable_graph(components, connections)
    loops: list[AlgebraicLoop] = []
    for nodes in _strongly_connected(edges):
        cycle = _find_cycle({n: [m for m in edges.get(n, ()) if m in nodes] for n in nodes}) or nodes
        text = " -> ".join(cycle)
        names = [c.name for c in components if any(n.startswith(c.name + ".") for n in nodes)]
        blocks = [n for n in names if by_name[n].kind != "fmu"]
        if blocks:
            raise ValueError(f"algebraic loop through direct feed-through: {text} (it runs through the Python "
                             f"block{'s' if len(blocks) > 1 else ''} {', '.join(blocks)}: a block is sampled once "
                             "per communication point, so the loop cannot be iterated; break it with a delay or "
                             "move the compliance into one FMU)")
        first = names[0]
        tear = tuple(c for c in connections if c.target == first and c.source in names
                     and f"{c.source}.{c.source_var}" in nodes and f"{c.target}.{c.target_var}" in nodes)
        torn = {f"{c.target}.{c.target_var}" for c in tear}
        rest = {n: [m for m in edges.get(n, ()) if m in nodes and m not in torn] for n in nodes}
        if _find_cycle(rest):
            raise ValueError(f"nested algebraic loops through direct feed-through: {text} stays cyclic after "
                             f"tearing the inputs of {first}; not supported")
        inside = [c for c in connections if c not in tear and f"{c.source}.{c.source_var}" in nodes
                  and f"{c.target}.{c.target_var}" in nodes]
        members = _topological(names, inside, by_name)
        loops.append(AlgebraicLoop(tuple(members), tear, text))
    shared = [m for k, loop in enumerate(loops) for m in loop.members
              if any(m in other.members for other in loops[k + 1:])]
    if shared:
        raise ValueError(f"algebraic loops share the component {shared[0]}: "
                         + "; ".join(str(loop) for loop in loops if shared[0] in loop.members)
                         + " (not supported: connect them so that they form one loop, or break one)")
    # Kahn on the components with each loop condensed into one node: a loop is evaluated whole, after
    # every component its members' inputs come from and before every component reading its outputs
    node_of = {m: f"loop {k}" for k, loop in enumerate(loops) for m in loop.members}
    nodes = list(dict.fromkeys(node_of.get(c.name, c.name) for c in components if c.evaluates_at_communication_points))
    before: dict[str, set[str]] = {n: set() for n in nodes}
    for conn in connections:
        source, target = node_of.get(conn.source, conn.source), node_of.get(conn.target, conn.target)
        feeds_through = any(conn.target_var in ins for ins in by_name[conn.target].feedthrough.values())
        if source in before and target in before and source != target and feeds_through:
            before[target].add(source)
    order: list[str] = []
    remaining = list(nodes)
    while remaining:
        ready = [n for n in remaining if before[n] <= set(order)]
        if not ready:
            raise ValueError("components feed through each other in a cycle: " + ", ".join(remaining))
        order.append(ready[0])
        remaining.remove(ready[0])
    loop_members = {f"loop {k}": list(loop.members) for k, loop in enumerate(loops)}
    order = [name for node in order for name in loop_members.get(node, [node])]
    return order, loops


def _find_cycle(edges: dict[str, list[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(node):
        state[node] = 1
        stack.append(node)
        for nxt in edges.get(node, ()):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(edges):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _topological(names: list[str], connections: list[Connection], by_name) -> list[str]:
    """Kahn's algorithm on 'A before B when A feeds an input of B that B feeds through';
    ties keep the declaration order, so the result never depends on hashing."""
    members = set(names)
    before: dict[str, list[str]] = {n: [] for n in names}
    for conn in connections:
        target = by_name[conn.target]
        feeds_through = any(conn.target_var in ins for ins in target.feedthrough.values())
        if conn.source in members and conn.target in members and feeds_through and conn.source != conn.target:
            if conn.source not in before[conn.target]:
                before[conn.target].append(conn.source)
    order: list[str] = []
    remaining = list(names)
    while remaining:
        ready = [n for n in remaining if all(p in order for p in before[n])]
        if not ready:
            raise ValueError("components feed through each other in a cycle: " + ", ".join(remaining))
        order.append(ready[0])
        remaining.remove(ready[0])
    return order


def stepping_order(components: list[Component], connections: list[Connection],
                   loops: list[AlgebraicLoop] = ()) -> list[str]:
    """The Gauss-Seidel order derived from the connection graph: a component whose input feeds an
    output directly steps after the component driving that input; otherwise declaration order.
    Inside an algebraic loop only the torn connections order the members: the member taking the
    torn inputs steps last, so every other member steps from the pair the loop was solved to at t_k
    (extrapolated from it with extrapolation on): a member's new output is consistent only once the
    loop is solved again at t_k+1."""
    members = {m: k for k, loop in enumerate(loops) for m in loop.members}
    tears = {c for loop in loops for c in loop.tear}
    kept = [c for c in connections if c in tears or not (c.source in members and members.get(c.target) == members[c.source])]
    return _topological([c.name for c in components], kept, {c.name: c for c in components})
