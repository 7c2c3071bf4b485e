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
    ("flapfsi.fmus.slaves.aero_load", "from ...cli import main\n", "must not depend on the app"),
    ("flapfsi.studies.analysis", "from flapfsi.studies.reference import one_way_model\n", "needs no FMI"),
    ("flapfsi.cli.table", "def f():\n    from flapfsi.tables import from_run\n", "goes through the public API"),
    ("flapfsi.cli.run", "from flapfsi.orchestrator.master import Master\n", "goes through the public API"),
    ("flapfsi.studies.monolithic", "from flapfsi.fmus.bet import strip_loads\n", "takes an aerodynamic model"),
    ("flapfsi.uvlm", "def f():\n    from flapfsi.fmus import bet_equations\n", "takes an aerodynamic model"),
])
def test_the_check_catches_a_bad_edge(module, source, words):
    found = layers.violations(module, source)
    assert len(found) == 1 and words in found[0] and module in found[0]


def test_allowed_edges_pass():
    assert layers.violations("flapfsi.cli", "import flapfsi.api\nfrom flapfsi.api.tables import from_run\n"
                             "from flapfsi.cli.common import say\nimport flapfsi.orchestrator.interrupts as i\n") == []
    assert layers.violations("flapfsi.api.running", "from flapfsi.orchestrator.master import Master\n"
                             "from flapfsi.fmus.build import build_fmus\n") == []
    assert layers.violations("flapfsi.fmus.slaves.aero_load", "from ..bet import strip_loads\nimport numpy\n") == []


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


# Issue 48: state made explicit. The module-level caches that remain, each one object whose
# lifetime is the process's, introduced by a comment that says so.
MODULE_CACHES = {"fmus/slaves/_base.py": "_IN_THIS_PROCESS", "orchestrator/sweep.py": "_WORKER",
                 "orchestrator/filecache.py": "KNOWN"}
SIGNAL_STATE = {"orchestrator/interrupts.py": {"_previous"}}     # the saved handlers: signals are the process's


def module_level_state(source: str) -> list[str]:
    """The names a module binds at its top level to an empty container (filled as it runs: a
    table of constants is not one) or an instance of its own classes, and the functions it
    memoises (functools.cache, lru_cache)."""
    tree = ast.parse(source)
    own = {n.name for n in tree.body if isinstance(n, ast.ClassDef)}
    found = []
    for node in tree.body:
        if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            v = node.value
            empty = ((isinstance(v, ast.Dict) and not v.keys) or (isinstance(v, (ast.List, ast.Set)) and not v.elts)
                     or (isinstance(v, ast.Call) and isinstance(v.func, ast.Name) and not v.args and v.func.id in (
                         "dict", "list", "set", "OrderedDict", "defaultdict", "WeakValueDictionary")))
            # an object of its own made empty (a table of constants is made with its contents)
            mutable = empty or (isinstance(v, ast.Call) and isinstance(v.func, ast.Name) and v.func.id in own
                                and not v.args and not v.keywords)
            if mutable:
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                found += [t.id for t in targets if isinstance(t, ast.Name)]
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                text = ast.unparse(d)
                if "cache" in text:
                    found.append(f"{node.name} (@{text})")
    return found


def test_at_most_three_module_level_caches_remain_each_saying_why():
    seen = {}
    for folder in ("fmus", "orchestrator", "flapfsi"):
        for path in sorted((REPO / folder).rglob("*.py")):
            rel = path.relative_to(REPO).as_posix()
            for name in module_level_state(path.read_text()):
                seen.setdefault(rel, set()).add(name)
    for rel, names in SIGNAL_STATE.items():
        seen[rel] = seen.get(rel, set()) - names
    seen = {rel: names for rel, names in seen.items() if names}
    assert seen == {rel: {name} for rel, name in MODULE_CACHES.items()}
    for rel, name in MODULE_CACHES.items():
        lines = (REPO / rel).read_text().splitlines()
        at = next(i for i, line in enumerate(lines) if line.startswith(f"{name} = "))
        assert "module-level cache" in " ".join(lines[max(at - 3, 0):at]) or "application's one memo" in " ".join(
            lines[max(at - 3, 0):at]), (rel, name)


def test_the_cache_check_sees_a_new_one():
    assert module_level_state("_SEEN = {}\nclass M:\n    pass\n_M = M()\nLIMIT = 3\n") == ["_SEEN", "_M"]
    assert module_level_state("import functools\n@functools.lru_cache(maxsize=8)\ndef f(x):\n    return x\n") == [
        "f (@functools.lru_cache(maxsize=8))"]
