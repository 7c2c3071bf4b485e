"""Shared fixtures: FMUs built once per session, into a temporary folder; each monolithic solution
solved once per test run (tests/solution_cache.py)."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

import flapfsi.studies.monolithic as monolithic
from flapfsi.fmus.build import build_fmus
from flapfsi.fmus.wing import WingModel
from flapfsi.library import DEFAULT_WING, PAPER_TABLE
from tests.solution_cache import cached
from tests.support import REPO, TOY_FMUS, plate_wing  # noqa: F401 - the fixtures' helpers


@pytest.fixture(scope="session", autouse=True)
def monolithic_solutions_once(tmp_path_factory):
    """The library's monolithic solutions (``solve_one_way``, which the reference, accuracy and
    analysis studies call) kept for the test run in a folder its pytest-xdist workers share: each
    worker's base temporary folder is inside the run's own."""
    run_folder = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        run_folder = run_folder.parent
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(monolithic, "solve_one_way", cached(monolithic.solve_one_way, run_folder / "monolithic"))
        yield


@pytest.fixture(scope="session")
def hawkmoth_fmus(tmp_path_factory) -> dict[str, Path]:
    """The kinematics, BET, table (with the paper's table) and structure FMUs for the shipped wing."""
    return build_fmus(DEFAULT_WING, tmp_path_factory.mktemp("fmus"), table=PAPER_TABLE)


@pytest.fixture(scope="session")
def hawkmoth_wing() -> WingModel:
    return WingModel.load(DEFAULT_WING)


@pytest.fixture(scope="session")
def fmus_for(tmp_path_factory):
    """Build FMUs for a WingModel: ``fmus_for(wing, "bet")`` -> path of the .fmu."""
    cache = {}

    def build(wing: WingModel, role: str) -> Path:
        key = (id(wing), role)
        if key not in cache:
            d = tmp_path_factory.mktemp("wingfmu")
            wing.save(d / "wing.npz")
            cache[key] = build_fmus(d / "wing.npz", d, roles=[role])[role]
        return cache[key]

    return build
