"""IQN-ILS (orchestrator.coupling.IQNILS) against an independent least squares, and its secant
property on linear problems."""
from __future__ import annotations

import numpy as np
import pytest

from flapfsi.orchestrator.coupling import IQNILS


def reference_update(x, h, rs, hs, history, scale, filter_, relaxation):
    """IQN-ILS written out: columns newest first (this step's differences, then the kept steps'),
    V scaled, QR1 filter by classical Gram-Schmidt column by column, numpy's lstsq."""
    r = h - x
    V = [rs[i] - rs[i - 1] for i in range(len(rs) - 1, 0, -1)]
    W = [hs[i] - hs[i - 1] for i in range(len(hs) - 1, 0, -1)]
    for old_V, old_W in reversed(history):
        V += old_V
        W += old_W
    if not V:
        return x + relaxation * r
    basis, kept = [], []
    for i, v in enumerate(V):
        v = v * scale
        rest = v - sum((b @ v) * b for b in basis)
        if np.linalg.norm(v) > 0 and np.linalg.norm(rest) >= filter_ * np.linalg.norm(v) and len(basis) < x.size:
            basis.append(rest / np.linalg.norm(rest))
            kept.append(i)
    if not kept:
        return x + relaxation * r
    Vk = np.column_stack([V[i] * scale for i in kept])
    c = np.linalg.lstsq(Vk, -(r * scale), rcond=None)[0]
    return h + np.column_stack([W[i] for i in kept]) @ c


@pytest.mark.parametrize("m, reuse, filter_", [(6, 8, 1e-2), (3, 2, 1e-1), (12, 8, 1e-3), (6, 0, 1e-2)])
def test_every_update_is_the_least_squares_one(m, reuse, filter_):
    """Steps of 1 to 7 iterations of a mildly nonlinear map, each update against the reference."""
    rng = np.random.default_rng(m + reuse)
    acc = IQNILS(relaxation=0.5, reuse=reuse, filter=filter_)
    A = rng.normal(size=(m, m)) * 0.4 / np.sqrt(m)
    history = []
    for step in range(14):
        b = rng.normal(size=m)
        scale = 1 / (1 + np.abs(rng.normal(size=m)))
        acc.start_step(scale)
        x = np.linalg.solve(np.eye(m) - A, b) + 0.05 * rng.normal(size=m)
        rs, hs = [], []
        for _ in range(1 + step % 7):
            h = A @ x + b + 0.05 * np.sin(3 * x)
            rs.append(h - x)
            hs.append(h)
            expected = reference_update(x, h, rs, hs, history, scale, filter_, 0.5)
            x = acc.next(x, h)
            # the filter works on the Gram matrix: round-off grows with the square of the
            # conditioning it allows, 1 / filter per kept column
            np.testing.assert_allclose(x, expected, rtol=1e-12 / filter_**2, atol=1e-12)
        acc.end_step()
        if len(rs) > 1:
            history.append(([rs[i] - rs[i - 1] for i in range(len(rs) - 1, 0, -1)],
                            [hs[i] - hs[i - 1] for i in range(len(hs) - 1, 0, -1)]))
        history = history[-reuse:] if reuse else []


def test_a_linear_problem_converges_in_its_dimension_and_then_at_once():
    """H(x) = A x + b: the secant columns span the Jacobian after m + 1 evaluations, so the
    first step reaches the fixed point (I - A)^-1 b by then; the next step, with a new b and
    the columns reused, in two evaluations."""
    m = 5
    rng = np.random.default_rng(3)
    A = rng.normal(size=(m, m)) * 0.5
    acc = IQNILS(relaxation=0.5, reuse=4, filter=1e-6)
    for evaluations in (m + 2, 2):
        b = rng.normal(size=m)
        exact = np.linalg.solve(np.eye(m) - A, b)
        acc.start_step(np.ones(m))
        x = np.zeros(m)
        for _ in range(evaluations):
            x = acc.next(x, A @ x + b)
        acc.end_step()
        np.testing.assert_allclose(x, exact, rtol=1e-10, atol=1e-12)


def test_a_filter_of_zero_keeps_every_independent_column():
    """``filter = 0`` (which the scenario accepts) drops only columns with nothing outside the span
    of the newer ones. It dropped every column, so IQN-ILS ran as constant relaxation: on the
    linear problem above the first step was still far from the fixed point after m + 2
    evaluations (-7.7 for -17.5), where the secant columns reach it."""
    m = 5
    rng = np.random.default_rng(3)
    A = rng.normal(size=(m, m)) * 0.5
    b = rng.normal(size=m)
    exact = np.linalg.solve(np.eye(m) - A, b)
    acc = IQNILS(relaxation=0.5, reuse=4, filter=0.0)
    acc.start_step(np.ones(m))
    x = np.zeros(m)
    for _ in range(m + 2):
        x = acc.next(x, A @ x + b)
    np.testing.assert_allclose(x, exact, rtol=1e-10, atol=1e-12)
    # a repeated evaluation adds a zero column, which is never kept (nor divided by)
    h = A @ x + b
    again = acc.next(x, h)
    assert np.all(np.isfinite(again))
    np.testing.assert_allclose(acc.next(x, h), exact, rtol=1e-10, atol=1e-12)


def test_the_convergence_measure_takes_each_group_by_its_own_norms():
    """preCICE's measures per group, all groups required, against norms worked out here: a group
    passes by its relative residual or by the absolute one; a group whose outputs are zero passes
    only with a zero residual; the worst relative residual is reported."""
    from flapfsi.orchestrator.coupling import ConvergenceMeasure
    groups = [slice(0, 2), slice(2, 5), slice(5, 6)]
    h = np.array([3.0, 4.0, 1e-3, 2e-3, 2e-3, 0.0])
    r = np.array([3e-7, 4e-7, 1e-10, 2e-10, 2e-10, 0.0])
    rel = [np.linalg.norm(r[g]) / np.linalg.norm(h[g]) if np.linalg.norm(h[g]) else 0.0 for g in groups]
    assert rel[0] == pytest.approx(1e-7) and rel[1] == pytest.approx(1e-7)
    ok, worst = ConvergenceMeasure(relative=2e-7).check(r, h, groups)
    assert ok and worst == pytest.approx(max(rel), rel=1e-15)
    assert not ConvergenceMeasure(relative=5e-8).check(r, h, groups)[0]
    assert ConvergenceMeasure(relative=5e-8, absolute=6e-7).check(r, h, groups)[0]   # |r| = 5e-7, 3e-10
    r[5] = 1e-12                                   # a residual where the outputs are zero
    ok, worst = ConvergenceMeasure(relative=2e-7).check(r, h, groups)
    assert not ok and worst == np.inf
    assert ConvergenceMeasure(relative=2e-7, absolute=1e-12).check(r, h, groups)[0]
