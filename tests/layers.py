"""The layering check run by ``make test``: who may import whom (docs/architecture.md).

    flapfsi (the application)      may import   flapfsi.orchestrator, flapfsi.fmus
    flapfsi.orchestrator (folder orchestrator/) imports neither flapfsi.fmus nor the application
    flapfsi.fmus (folder fmus/)    imports neither flapfsi.orchestrator nor the application, and
                                   of third-party code only numpy and pythonfmu (what the FMUs ship)
    the studies of the equations   (model, harmonic balance and Floquet, the monolithic solution)
                                   import no FMI: not the master, not fmpy
    flapfsi.cli (the command)      imports the application only through its public API
                                   (flapfsi.api and its modules); of the layers below only the
                                   signal handling (orchestrator.interrupts), on before anything loads
    the application                has no import cycle (``cycles``)

Every import counts, including those inside functions (a lazy import still couples the layers).
import-linter cannot see this project's layout (fmus/ and orchestrator/ are mapped into the
flapfsi namespace from folders beside flapfsi/), so this reads the source with ``ast``.

    python -m tests.layers        # prints each violation, exit 1 if there is one
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FOLDERS = {"fmus": "flapfsi.fmus", "orchestrator": "flapfsi.orchestrator", "flapfsi": "flapfsi"}
STDLIB = set(sys.stdlib_module_names)
FMU_THIRD_PARTY = {"numpy", "pythonfmu"}
BUILD_TIME = {"flapfsi.fmus.build": {"fmpy"}}     # the builder is not shipped; it finds fmpy's C headers
# Studies that are plain mathematics on a physics-level model: no FMI, no master.
CLI_MAY_IMPORT = ("flapfsi.api", "flapfsi.cli", "flapfsi.orchestrator.interrupts")
# The BET's kernel and equations: the application reaches them through the aerodynamic protocol.
BEHIND_THE_PROTOCOL = ("flapfsi.fmus.bet", "flapfsi.fmus.bet_equations")
PURE = {"flapfsi.flight", "flapfsi.studies.model", "flapfsi.studies.analysis", "flapfsi.studies.monolithic", "flapfsi.studies.direct"}


def layer(module: str) -> str | None:
    """'fmus', 'orchestrator' or 'app' for a flapfsi module, None for any other."""
    if module == "flapfsi.fmus" or module.startswith("flapfsi.fmus."):
        return "fmus"
    if module == "flapfsi.orchestrator" or module.startswith("flapfsi.orchestrator."):
        return "orchestrator"
    if module == "flapfsi" or module.startswith("flapfsi."):
        return "app"
    return None


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    parts[0] = FOLDERS[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    """(line, imported module) of every import statement in ``source``, relative ones resolved."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module
            out.append((node.lineno, name))
    return out


def imported_names(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    """(line, ``module.name``) of every ``from module import name``: the name may be a module
    (``from flapfsi.fmus import bet``)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            base = imports(ast.unparse(node) + "\n", module, is_package)[0][1]
            out += [(node.lineno, f"{base}.{a.name}") for a in node.names if a.name != "*"]
    return out


def violations(module: str, source: str, is_package: bool = False) -> list[str]:
    """What ``module`` (with this source) imports that its layer may not."""
    own = layer(module)
    found = []
    for line, target in imports(source, module, is_package):
        other = layer(target)
        top = target.split(".")[0]
        if own == "fmus" and other in ("orchestrator", "app"):
            found.append(f"{module}:{line}: imports {target}: the FMUs' code must not depend on the {other}")
        elif own == "fmus" and other is None and top not in STDLIB and top not in FMU_THIRD_PARTY:
            found.append(f"{module}:{line}: imports {target}: the FMUs ship only numpy, pythonfmu and the "
                         f"standard library")
        elif own == "orchestrator" and other in ("fmus", "app"):
            found.append(f"{module}:{line}: imports {target}: the master knows FMI, not the {other}")
        elif module in PURE and (other == "orchestrator" or top == "fmpy" or (other == "app" and target not in PURE)):
            found.append(f"{module}:{line}: imports {target}: a study of the equations needs no FMI")
        elif (module == "flapfsi.cli" or module.startswith("flapfsi.cli.")) and other is not None and not any(
                target == a or target.startswith(a + ".") for a in CLI_MAY_IMPORT):
            found.append(f"{module}:{line}: imports {target}: the command line goes through the public API "
                         f"(flapfsi.api)")
    if own == "app":
        for line, target in imports(source, module, is_package) + imported_names(source, module, is_package):
            if target in BEHIND_THE_PROTOCOL:
                found.append(f"{module}:{line}: imports {target}: the application takes an aerodynamic model "
                             f"(flapfsi.fmus.aero_models), not the BET's own modules")
    return found


def app_graph(sources: dict[str, tuple[str, bool]]) -> dict[str, set[str]]:
    """Application module -> the application modules it imports (any import, lazy ones too;
    ``from flapfsi import tables`` counts as importing ``flapfsi.tables``), from ``{module: (source,
    is_package)}``."""
    known = set(sources)
    graph = {}
    for module, (source, is_package) in sources.items():
        edges = set()
        for node in ast.walk(ast.parse(source)):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = imports(ast.unparse(node) + "\n", module, is_package)[0][1]
                names = [f"{base}.{a.name}" for a in node.names]
            for name in names:
                while name and name not in known:
                    name = name.rpartition(".")[0]
                # a package's own submodules import it first whatever they name: no edge back to it
                if name and name != module and layer(name) == "app" and not module.startswith(name + "."):
                    edges.add(name)
        graph[module] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``: its strongly connected components of more than one module,
    each sorted (the master's own Tarjan, orchestrator.graph)."""
    from flapfsi.orchestrator.graph import strongly_connected_components
    nodes = sorted(graph)
    edges = {(a, b) for a, targets in graph.items() for b in targets if b in graph}
    return [sorted(c) for c in strongly_connected_components(nodes, edges) if len(c) > 1]


def check(repo: Path = REPO) -> list[str]:
    found, app = [], {}
    for folder in FOLDERS:
        for path in sorted((repo / folder).rglob("*.py")):
            module = module_name(path)
            allowed = BUILD_TIME.get(module, set())
            found += [v for v in violations(module, path.read_text(), path.name == "__init__.py")
                      if not any(f"imports {a}" in v for a in allowed)]
            if layer(module) == "app":
                app[module] = (path.read_text(), path.name == "__init__.py")
    found += [f"import cycle in the application: {' -> '.join(c)}" for c in cycles(app_graph(app))]
    return found


if __name__ == "__main__":
    problems = check()
    for p in problems:
        print(p)
    print(f"layers: {len(problems)} violation(s)" if problems else "layers: ok (fmus, orchestrator, application)")
    sys.exit(1 if problems else 0)
