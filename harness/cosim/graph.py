"""The connection graph: algebraic loops and the Gauss-Seidel order.

Gauss-Seidel order (unless ``RunSettings.order`` gives it explicitly):

1. Components are nodes and each connection an edge source -> target. Strongly connected
   components (cycles) are sorted topologically, sources before targets; ties keep the
   order of ``System.components``.
2. Inside a cycle, the components with no direct feedthrough within the cycle step first:
   none of their outputs that feed the cycle depends on one of their inputs fed by it
   (per the model description's output dependencies; none declared means "depends on
   every input"). The remaining members are ordered by the same rule, recursively; if none
   qualifies, the system's component order breaks the tie.

A cycle in which every link passes through direct feedthrough (``a.y -> b.u``, ``b.u``
feeds ``b.y``, ``b.y -> a.u``, ``a.u`` feeds ``a.y``) is an algebraic loop
(:func:`find_algebraic_loop`); the master refuses it at setup, in both algorithms.
"""
from __future__ import annotations

import heapq
from typing import Mapping, Sequence

from .system import Connection
from .variables import ComponentModel

__all__ = ["find_algebraic_loop", "gauss_seidel_order"]


def find_algebraic_loop(models: Mapping[str, ComponentModel], connections: Sequence[Connection]) -> list[str] | None:
    """A cycle of direct feedthrough as ``["a.y", "b.u", "b.y", "a.u", "a.y"]``, or None.

    Nodes are connected variables; edges are the connections (output -> input) and each
    FMU's declared dependencies (input -> output it feeds through to).
    """
    succ: dict[tuple[str, str], list[tuple[str, str]]] = {}
    inputs_of: dict[str, list[str]] = {}
    outputs_of: dict[str, list[str]] = {}
    for con in connections:
        succ.setdefault((con.source, con.source_variable), []).append((con.target, con.target_variable))
        inputs_of.setdefault(con.target, []).append(con.target_variable)
        outputs_of.setdefault(con.source, []).append(con.source_variable)
    for comp, ins in inputs_of.items():
        for i in ins:
            succ[(comp, i)] = [(comp, o) for o in outputs_of.get(comp, ()) if models[comp].depends(o, i)]

    state: dict[tuple[str, str], int] = {}  # 1 on the DFS stack, 2 done
    stack: list[tuple[str, str]] = []

    def visit(node: tuple[str, str]) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in succ.get(node, ()):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                return [f"{c}.{v}" for c, v in cycle]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(succ):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _strongly_connected(nodes: Sequence[str], succ: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm; members of each component in ``nodes`` order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    result: list[list[str]] = []
    rank = {n: i for i, n in enumerate(nodes)}

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(succ.get(v, ()), key=rank.__getitem__):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            members = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                members.append(w)
                if w == v:
                    break
            result.append(sorted(members, key=rank.__getitem__))

    for v in nodes:
        if v not in index:
            visit(v)
    return result


def gauss_seidel_order(models: Mapping[str, ComponentModel], connections: Sequence[Connection],
                       names: Sequence[str] | None = None) -> list[str]:
    """The Gauss-Seidel stepping order of the components ``names`` (the rule: module docstring).

    Examples
    --------
    >>> gauss_seidel_order(master.models, system.connections)   # doctest: +SKIP
    ['road', 'plant', 'controller']
    """
    names = list(models) if names is None else list(names)
    members = set(names)
    rank = {n: i for i, n in enumerate(names)}
    links = [c for c in connections if c.source in members and c.target in members]
    succ: dict[str, set[str]] = {n: set() for n in names}
    for con in links:
        succ[con.source].add(con.target)

    sccs = _strongly_connected(names, succ)
    scc_of = {n: i for i, scc in enumerate(sccs) for n in scc}
    indegree = [0] * len(sccs)
    dag: list[set[int]] = [set() for _ in sccs]
    for con in links:
        a, b = scc_of[con.source], scc_of[con.target]
        if a != b and b not in dag[a]:
            dag[a].add(b)
            indegree[b] += 1
    ready = [(rank[scc[0]], i) for i, scc in enumerate(sccs) if indegree[i] == 0]
    heapq.heapify(ready)
    order: list[str] = []
    while ready:
        _, i = heapq.heappop(ready)
        order += _order_cycle(sccs[i], models, links)
        for j in dag[i]:
            indegree[j] -= 1
            if indegree[j] == 0:
                heapq.heappush(ready, (rank[sccs[j][0]], j))
    return order


def _order_cycle(scc: list[str], models: Mapping[str, ComponentModel], links: list[Connection]) -> list[str]:
    if len(scc) == 1:
        return list(scc)
    inside = set(scc)

    def feeds_through(name: str) -> bool:
        ins = [c.target_variable for c in links if c.target == name and c.source in inside]
        outs = [c.source_variable for c in links if c.source == name and c.target in inside]
        return any(models[name].depends(o, i) for o in outs for i in ins)

    first = [n for n in scc if not feeds_through(n)] or scc[:1]
    rest = [n for n in scc if n not in first]
    return first + gauss_seidel_order(models, links, rest)
