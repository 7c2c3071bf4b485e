"""The layers are enforced: the tree passes the check, and the check catches a wrong-way import."""
import ast
from pathlib import Path

import pytest

from tests import layers

REPO = Path(__file__).resolve().parents[1]


def test_the_tree_keeps_its_layers():
    assert layers.check() == []


@pytest.mark.parametrize("module, source, words", [
    ("flapfsi.orchestrator.master", "from flapfsi.fmus.bet import strip_loads\n", "the master knows FMI, not the fmus"),
    ("flapfsi.orchestrator.sweep", "def f():\n    from flapfsi.sweeps import WingMetrics\n", "not the app"),
    ("flapfsi.fmus.bet", "from ..orchestrator.harmonics import harmonics\n", "must not depend on the orchestrator"),
    ("flapfsi.fmus.modal", "import scipy.integrate\n", "ship only numpy, pythonfmu and the standard library"),
    ("flapfsi.fmus.slaves.bet_load", "from ...cli import main\n", "must not depend on the app"),
    ("flapfsi.studies.analysis", "from flapfsi.studies.reference import one_way_model\n", "needs no FMI"),
    ("flapfsi.cli.table", "def f():\n    from flapfsi.tables import from_run\n", "goes through the public API"),
    ("flapfsi.cli.run", "from flapfsi.orchestrator.master import Master\n", "goes through the public API"),
])
def test_the_check_catches_a_bad_edge(module, source, words):
    found = layers.violations(module, source)
    assert len(found) == 1 and words in found[0] and module in found[0]


def test_allowed_edges_pass():
    assert layers.violations("flapfsi.cli", "import flapfsi.api\nfrom flapfsi.api.tables import from_run\n"
                             "from flapfsi.cli.common import say\nimport flapfsi.orchestrator.interrupts as i\n") == []
    assert layers.violations("flapfsi.api.running", "from flapfsi.orchestrator.master import Master\n"
                             "from flapfsi.fmus.build import build_fmus\n") == []
    assert layers.violations("flapfsi.fmus.slaves.bet_load", "from ..bet import strip_loads\nimport numpy\n") == []


MAX_LINES = 80


def test_no_function_is_longer_than_80_lines():
    long = []
    for folder in ("fmus", "orchestrator", "flapfsi"):
        for path in (REPO / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_LINES:
                        long.append(f"{path.relative_to(REPO)}:{node.lineno} {node.name} ({n} lines)")
    assert long == [], "\n".join(long)


def test_the_check_catches_an_import_cycle_in_the_application():
    """library and physical imported each other (lazily, inside functions: still a cycle)."""
    sources = {
        "flapfsi.library": ("def check():\n    from flapfsi.physical import flight_problems\n", False),
        "flapfsi.physical": ("def wing():\n    from flapfsi import library\n", False),
        "flapfsi.figures": ("from flapfsi.runs import RunData\n", False),
        "flapfsi.runs": ("import numpy\n", False),
        "flapfsi.cli": ("def main():\n    from flapfsi.cli import run\n", True),
        "flapfsi.cli.run": ("from flapfsi.cli.common import say\n", False),
        "flapfsi.cli.common": ("", False),
    }
    assert layers.cycles(layers.app_graph(sources)) == [["flapfsi.library", "flapfsi.physical"]]
    sources["flapfsi.runs"] = ("def plot():\n    from flapfsi.figures import plot_runs\n", False)
    assert sorted(layers.cycles(layers.app_graph(sources))) == [["flapfsi.figures", "flapfsi.runs"],
                                                               ["flapfsi.library", "flapfsi.physical"]]


MAX_MODULE_LINES = 400


def test_no_application_module_is_longer_than_400_lines():
    """Issue 48: the application in modules by concept (api.py held seven concepts in 947 lines)."""
    long = [f"{p.relative_to(REPO)} ({n} lines)" for p in sorted((REPO / "flapfsi").rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]
    assert long == [], "\n".join(long)


def test_no_slave_module_is_longer_than_300_lines():
    """Issue 48: the slave base split by responsibility (it was 629 lines and 47 methods)."""
    long = [f"{p.relative_to(REPO)} ({n} lines)" for p in sorted((REPO / "fmus" / "slaves").glob("*.py"))
            if (n := len(p.read_text().splitlines())) > 300]
    assert long == [], "\n".join(long)
