"""Every dotted module path that the code, its messages and the docs name exists: a renamed module
leaves no stale pointer behind (``fmus.wing_tools`` for ``flapfsi.wings.tools``, say)."""
import importlib
import re
import subprocess

import pytest

from tests.support import REPO

# flapfsi.x.y, fmus.x, orchestrator.x: not a TOML table ([fmus.aero]), an attribute chain
# (sc.fmus.values), a call, a path or a file name (docs/fmus.md, .flapfsi.lock).
DOTTED = re.compile(r"(?<![\w.\[/\-])(flapfsi|fmus|orchestrator)((?:\.[A-Za-z_]\w*)+)(?![\w(\-/])")
FILE_SUFFIXES = {"md", "py", "toml", "csv", "npz", "json", "fmu", "ssp", "txt", "lock", "html", "png"}


def named_paths() -> dict[str, str]:
    files = subprocess.run(["git", "ls-files", "*.py", "*.md"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    found = {}
    for f in (f for f in files if f != "tests/test_names.py"):     # its own examples name stale paths
        for m in DOTTED.finditer((REPO / f).read_text()):
            if m.group(0).rsplit(".", 1)[-1] not in FILE_SUFFIXES:
                found.setdefault(m.group(0), f)
    return found


def resolves(name: str) -> bool:
    """The longest importable module prefix of ``name`` (fmus. and orchestrator. are flapfsi's),
    then attributes for the rest."""
    parts = name.split(".")
    if parts[0] != "flapfsi":
        parts.insert(0, "flapfsi")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attribute in parts[i:]:
                obj = getattr(obj, attribute)
        except AttributeError:
            return False
        return True
    return False


def test_the_scan_finds_the_names_it_should():
    found = named_paths()
    assert "flapfsi.fmus.bet" in found and "flapfsi.studies.monolithic" in found
    assert len(found) > 40
    assert not resolves("fmus.wing_tools") and not resolves("flapfsi.fmus.bet.no_such_function")
    assert resolves("fmus.wing.modal_force") and resolves("orchestrator.harmonics.last_period_window")


@pytest.mark.parametrize("name, where", sorted(named_paths().items()))
def test_every_named_module_path_imports(name, where):
    assert resolves(name), f"{where} names {name}, which does not exist"
