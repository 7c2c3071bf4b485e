"""Stepping order from the connection graph.

Gauss-Seidel steps an FMU after every FMU it takes inputs from, so it sees their end-of-step
outputs. The order is topological on the strongly connected components (Tarjan); inside a
component with feedback, and between independent FMUs, the scenario's order decides.
"""
from __future__ import annotations


def strongly_connected_components(nodes: list[str], edges: set[tuple[str, str]]) -> list[list[str]]:
    succ = {n: [t for (s, t) in sorted(edges, key=lambda e: nodes.index(e[1])) if s == n] for n in nodes}
    index, low, on_stack, stack, comps = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in succ[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            comps.append(sorted(comp, key=nodes.index))

    for n in nodes:
        if n not in index:
            visit(n)
    return comps


def stepping_order(nodes: list[str], edges: set[tuple[str, str]]) -> list[str]:
    """FMUs ordered so that, outside feedback loops, every source precedes its targets."""
    comps = strongly_connected_components(nodes, edges)
    comp_of = {n: i for i, c in enumerate(comps) for n in c}
    preds = {i: set() for i in range(len(comps))}
    for s, t in edges:
        if comp_of[s] != comp_of[t]:
            preds[comp_of[t]].add(comp_of[s])
    order, done = [], set()
    remaining = sorted(range(len(comps)), key=lambda i: min(nodes.index(n) for n in comps[i]))
    while remaining:
        ready = next(i for i in remaining if preds[i] <= done)
        remaining.remove(ready)
        done.add(ready)
        order.extend(comps[ready])
    return order
