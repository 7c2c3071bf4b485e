"""The documentation's examples run (with a few wingbeats), and the site builds without a warning."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.support import REPO

EXAMPLES = sorted((REPO / "docs" / "examples").glob("plot_*.py"))


def run_example(path, cwd, tmpdir):
    env = {**os.environ, "FLAPFSI_QUICK": "1", "MPLBACKEND": "Agg", "TMPDIR": str(tmpdir)}
    return subprocess.run([sys.executable, str(path)], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_there_are_the_examples_the_docs_promise():
    names = {p.stem for p in EXAMPLES}
    for topic in ("hover_air_vacuum", "five_wings", "own_wing", "two_way", "forward_flight", "table_swap", "sweep",
                  "other_master"):
        assert any(topic in n for n in names), topic


@pytest.mark.slow
@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_every_example_runs(path, tmp_path):
    """Each example runs as a reader would run it, and leaves nothing in the temporary folder
    (the FMUs another master unpacked, a sweep's folder and Dask's scratch space stayed there)."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    done = run_example(path, tmp_path, scratch)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr and "Warning" not in done.stderr, done.stderr[-3000:]
    assert sorted(p.name for p in scratch.iterdir()) == []
    if path.stem.endswith("other_master"):        # a master of 25 lines on FMPy is flapfsi.run, bit for bit
        assert done.stdout.count("largest difference 0 of") == 2, done.stdout
    if path.stem.endswith("two_way"):             # co-simulation and the monolithic solution of the same equations
        rows = {line.split("|q_1|")[0].strip(): line for line in done.stdout.splitlines() if "|q_1|" in line}
        cosim, mono = (float(rows[k].split("at w ")[1].split(",")[0]) for k in ("two-way, co-simulation",
                                                                                  "two-way, monolithic"))
        assert abs(cosim - mono) <= 2e-3 * mono, done.stdout


def test_the_five_wing_study_is_ten_lines():
    text = (REPO / "docs" / "examples" / "plot_2_five_wings.py").read_text()
    study = text.split("# the study:")[1].strip().splitlines()
    assert len(study) <= 11, study                 # its comment line and ten of Python


@pytest.mark.slow
def test_the_documentation_builds_without_warnings(tmp_path):
    """Sphinx with -W: the API reference from the docstrings (numpydoc: every parameter
    documented), the pages through MyST; the examples' pages without running them again."""
    import shutil
    docs = shutil.copytree(REPO / "docs", tmp_path / "docs", ignore=shutil.ignore_patterns("gallery", "runs"))
    (tmp_path / "tmp").mkdir()
    # the gallery run (quick: a few wingbeats, about 20 s) and written into the copy, in its own folder
    env = {**os.environ, "FLAPFSI_QUICK": "1", "MPLBACKEND": "Agg", "TMPDIR": str(tmp_path / "tmp")}
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q", "-b", "html",
                           "-d", str(tmp_path / "doctrees"), str(docs), str(tmp_path / "html")],
                          capture_output=True, text=True, env=env, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    pages = sorted((tmp_path / "html" / "gallery").glob("plot_*.html"))
    assert len(pages) == len(EXAMPLES)
    for page in pages:                       # no stray repr of a block's last value (a Legend, a Text)
        text = page.read_text()
        assert "object at 0x" not in text and "Text(" not in text, page.name
    import re
    five = (tmp_path / "html" / "gallery" / "plot_2_five_wings.html").read_text()
    five = re.sub(r"<[^>]+>", "", re.sub(r"<img [^>]*>", "[figure]", five))
    assert five.index("the study") < five.index("for f in f_2") < five.index("[figure]")     # the figure after its code
    index = (tmp_path / "html" / "gallery" / "index.html").read_text()
    for name in (p.name for p in EXAMPLES if p.name in index):
        assert (REPO / "docs" / "examples" / name).is_file()
    assert "plot_hover.py" not in (REPO / "docs" / "examples" / "README.rst").read_text()
    api = (tmp_path / "html" / "api.html").read_text()
    import flapfsi
    for name in flapfsi.__all__:
        assert f'id="flapfsi.{name}"' in api, name
    for name in ("Run.time", "Scenario.with_steps", "Scenario.with_time", "Scenario.parameters_of"):
        assert f'id="flapfsi.{name}"' in api, name


def test_the_examples_code_fits_the_documentations_column():
    """88 characters: the pages show the code without scrolling sideways (the docstring is
    prose, wrapped by the page)."""
    import ast
    for path in EXAMPLES:
        text = path.read_text()
        doc = ast.parse(text).body[0]
        prose = range(doc.lineno, doc.end_lineno + 1) if isinstance(doc, ast.Expr) else range(0)
        long = [i for i, line in enumerate(text.splitlines(), 1) if len(line) > 88 and i not in prose]
        assert long == [], f"{path.name}: lines {long}"
