"""The test run's cache of monolithic solutions (tests/solution_cache.py) gives back exactly what
was solved, and solves anew when any input differs, by as little as one ulp or one array entry."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import flapfsi.studies.monolithic as monolithic
from flapfsi.fmus.bet import AeroCoefficients
from flapfsi.fmus.kinematics import HarmonicKinematics
from flapfsi.fmus.wing import WingModel
from flapfsi.kinematics_tools import kinematics_table
from flapfsi.library import DEFAULT_WING
from tests.solution_cache import Uncacheable, cached, key_of
from tests.support import REPO


def counting(calls):
    def solve(wing, kinematics, coef, t_eval, n_strips=20, **options):
        calls.append(1)
        return {"time": np.asarray(t_eval, float), "q": np.outer(t_eval, wing.f_n) * coef.rho}
    return solve


def test_the_same_call_is_read_back_bit_for_bit_and_any_changed_input_solved_anew(tmp_path):
    wing, coef, t = WingModel.load(DEFAULT_WING), AeroCoefficients(), np.linspace(0.0, 0.04, 11)
    calls, counts = [], {}
    solve = cached(counting(calls), tmp_path, counts)
    first = solve(wing, HarmonicKinematics(), coef, t, 20, rtol=1e-10)
    again = solve(wing, HarmonicKinematics(), coef, t.copy(), 20, rtol=1e-10)
    assert counts == {"solved": 1, "read": 1} and len(calls) == 1
    assert again.keys() == first.keys()
    for k in first:
        assert again[k].dtype == first[k].dtype and np.array_equal(again[k], first[k])

    stiffer = dataclasses.replace(wing, f_n=wing.f_n.copy())
    stiffer.f_n[-1] = math.nextafter(stiffer.f_n[-1], math.inf)
    changed = [
        ((stiffer, HarmonicKinematics(), coef, t, 20), {"rtol": 1e-10}),
        ((wing, dataclasses.replace(HarmonicKinematics(), f=math.nextafter(HarmonicKinematics().f, 0)), coef, t, 20),
         {"rtol": 1e-10}),
        ((wing, HarmonicKinematics(), AeroCoefficients(rho=math.nextafter(coef.rho, 2)), t, 20), {"rtol": 1e-10}),
        ((wing, HarmonicKinematics(), coef, t[:-1], 20), {"rtol": 1e-10}),
        ((wing, HarmonicKinematics(), coef, t, 21), {"rtol": 1e-10}),
        ((wing, HarmonicKinematics(), coef, t, 20), {"rtol": 1e-11}),
        ((wing, HarmonicKinematics(), coef, t, 20), {"rtol": 1e-10, "U": np.array([-1.0, 0.0, 0.0])}),
        ((wing, HarmonicKinematics(), coef, t, 20), {"rtol": 1e-10, "two_way": True}),
    ]
    for args, kwargs in changed:
        solve(*args, **kwargs)
    assert counts == {"solved": 1 + len(changed), "read": 1}


def test_measured_kinematics_key_by_their_spline_and_a_callable_is_solved_uncached(tmp_path):
    table = kinematics_table(REPO / "scenarios" / "kinematics" / "synthetic_hover.csv", 25.0)
    wing, coef, t = WingModel.load(DEFAULT_WING), AeroCoefficients(), np.linspace(0.0, 0.01, 3)
    assert key_of("s", (wing, table, coef, t), {}) == key_of("s", (wing, table, coef, t.copy()), {})
    assert key_of("s", (wing, table, coef, t), {}) != key_of("s", (wing, HarmonicKinematics(), coef, t), {})
    with pytest.raises(Uncacheable):
        key_of("s", (wing, lambda t: t, coef, t), {})
    calls, counts = [], {}
    solve = cached(counting(calls), tmp_path, counts)
    solve(wing, table, coef, t, 20, zeta=lambda k: 0.0)
    solve(wing, table, coef, t, 20, zeta=lambda k: 0.0)
    assert counts == {"uncached": 2} and len(calls) == 2


def test_the_suite_solves_through_the_cache_and_it_gives_what_the_solver_gives(tmp_path):
    solve = monolithic.solve_one_way
    assert solve.__wrapped__ is not solve        # conftest's monolithic_solutions_once is on
    wing, t = WingModel.load(DEFAULT_WING), np.linspace(0.0, 0.002, 5)
    direct = solve.__wrapped__(wing, HarmonicKinematics(), AeroCoefficients(), t)
    counts = {}
    through = cached(solve.__wrapped__, tmp_path, counts)
    through(wing, HarmonicKinematics(), AeroCoefficients(), t)
    read = through(wing, HarmonicKinematics(), AeroCoefficients(), t)
    assert counts == {"solved": 1, "read": 1}
    for k in direct:
        assert np.array_equal(read[k], direct[k]), k
