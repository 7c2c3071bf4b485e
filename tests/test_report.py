"""flapfsi report: the page parses, embeds every figure, references nothing outside itself, and its
table holds the numbers of the runs it made."""
import json
from html.parser import HTMLParser

import numpy as np
import pytest

from flapfsi.cli import main
from flapfsi.figures import CAPTIONS, read_table
from flapfsi.fmus.wing import WingModel
from flapfsi.orchestrator.harmonics import as_complex
from tests.support import REPO


class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.external, self.cells, self.captions = [], [], [], []
        self._in_caption = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self._in_caption = tag == "figcaption"
        if tag == "img":
            self.images.append(attrs.get("src", ""))
        for key in ("src", "href"):
            if key in attrs and not attrs[key].startswith("data:"):
                self.external.append((tag, attrs[key]))
        if tag in ("script", "link", "iframe"):
            self.external.append((tag, attrs))

    def handle_endtag(self, tag):
        self._in_caption = False

    def handle_data(self, data):
        if self._in_caption:
            self.captions.append(data)
        if "http://" in data or "https://" in data:
            self.external.append(("text", data))


@pytest.fixture(scope="module")
def report(tmp_path_factory, hawkmoth_fmus):
    """``flapfsi report`` once (its runs are the expensive part): the folder it made, from a copy
    of the shipped scenarios outside the source tree (``--scenarios``), as an installed flapfsi
    is used."""
    import shutil
    out = tmp_path_factory.mktemp("report")
    shutil.copytree(REPO / "scenarios", out / "mine", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    assert main(["--build-dir", str(hawkmoth_fmus["bet"].parent), "report", "--out", str(out / "rep"),
                 "--scenarios", str(out / "mine")]) == 0
    summary = json.loads((out / "rep" / "runs" / "hover" / "summary.json").read_text())
    assert summary["scenario"] == str(out / "mine" / "hover.toml")
    return out


@pytest.mark.slow
@pytest.mark.xdist_group("report")
def test_the_report(report, hawkmoth_fmus):
    build = str(hawkmoth_fmus["bet"].parent)
    page = Page()
    page.feed((report / "rep" / "report.html").read_text())
    assert len(page.images) >= 11 and all(src.startswith("data:image/png;base64,") and len(src) > 1000
                                          for src in page.images)
    assert page.external == []
    rows = {r["quantity"]: r for r in json.loads((report / "rep" / "report.json").read_text())["rows"]}
    runs = report / "rep" / "runs"
    summary = {n: json.loads((runs / n / "summary.json").read_text())["harmonics"]
               for n in ("hover", "hover_vacuum", "hover_cfd_table")}
    X = lambda run, var: as_complex(summary[run][var])                                       # noqa: E731
    assert rows["Table 4, BET: |Q_1| at w"]["ours"] == abs(X("hover", "aero.Q[1]")[1])
    assert rows["Table 4, BET: angle Q_2 at 3w [rad]"]["ours"] == float(np.angle(X("hover", "aero.Q[2]")[3]))
    for label in ("|Q_1| at w", "|Q_2| at 3w", "angle Q_1 at 3w [rad]"):       # the table replays the paper's CFD
        r = rows[f"Table 4, CFD: {label}"]
        assert r["ours"] == pytest.approx(r["paper"], abs=2e-3), label
    assert rows["|q_1| air over vacuum at w"]["ours"] == pytest.approx(
        abs(X("hover", "structure.q[1]")[1]) / abs(X("hover_vacuum", "structure.q[1]")[1]), rel=1e-12)
    wing = WingModel.load(REPO / "scenarios" / "wings" / "hawkmoth.npz")
    assert rows["mass [mg]"]["ours"] == pytest.approx(1e6 * wing.mass, rel=1e-12)
    spanwise = read_table(report / "rep" / "figures" / "spanwise" / "spanwise.csv")
    assert rows["spanwise force centre r_F [cm], BET"]["ours"] == pytest.approx(
        100 * spanwise["r_F [m] (time-averaged)"][0], rel=1e-12)
    # a difference only where one means something: percentage points between two percentages
    for k in (1, 2):
        r = rows[f"Table 4: BET above CFD, |Q_{k}| at w [%]"]
        assert r["difference"] == f"{r['ours'] - r['paper']:+.1f} percentage points"
    assert rows["Table 4, BET: angle Q_1 at w [rad]"]["difference"].endswith(" rad")
    assert rows["q_2 in air: |3w| over |w| (paper: 3w dominates)"]["difference"] == ""
    for k, dominant in ((1, "inertial-elastic force dominates mode 1"), (2, "aerodynamic force dominates mode 2")):
        assert dominant in rows[f"inertial over aerodynamic modal force, mode {k}, at w (BET)"]["note"]
    # the paper has no CFD normal force: the page's BET-against-CFD section draws no Fig. 6 of BET alone
    assert page.captions.count(CAPTIONS["normal_force"]) == 1
    # no plotted line for a quantity a run does not have: the CFD table and vacuum have no F_N
    for folder, without in (("bet_cfd", "hover in air (CFD table)"), ("air_vacuum", "hover in vacuum")):
        curves = read_table(report / "rep" / "figures" / folder / "normal_force.csv")
        assert curves and not any(name.startswith(without + ":") for name in curves), folder
        assert any(name.startswith("hover in air (BET):") for name in curves), folder
    # issue 26: what the wing does, in air, in vacuum and two-way, as the runs' summaries say
    physical = {r["quantity"]: r for r in json.loads((report / "rep" / "report.json").read_text())["physical"]}
    ph = {k: json.loads((runs / n / "summary.json").read_text())["physical"]
          for k, n in (("air", "hover"), ("vacuum", "hover_vacuum"), ("two_way", "hover_bilateral"))}
    for key in ("air", "vacuum", "two_way"):
        for label, name in (("maximum tip deflection over the tip chord [mm]", "tip_max_deflection_mm"),
                            ("minimum elastic twist at 90 % span [deg]", "twist_min_deg")):
            assert physical[label][key] == ph[key]["deformation"][name]
        assert physical["mean lift F . up [mN]"][key] == pytest.approx(1e3 * ph[key]["lift"]["mean_N"], rel=1e-12)
        assert abs(physical["energy balance: (forcing - dissipated) / dissipated [%]"][key]) < 1.0
    assert physical["weight support, two wings [%]"]["vacuum"] == 0.0
    assert 50 < physical["weight support, two wings [%]"]["air"] < 200
    assert "What the wing does" in (report / "rep" / "report.html").read_text()
    # captions in words, not file stems
    assert len(page.captions) == len(page.images) and set(page.captions) <= set(CAPTIONS.values()), page.captions
    # a second report reuses completed runs and their analysis, and says the same
    before = [(runs / f).stat().st_mtime_ns for f in ("hover/results.csv", "hover_analysis.json")]
    table = (report / "rep" / "report.json").read_text()
    assert main(["--build-dir", build, "report", "--out", str(report / "rep"), "--scenarios", str(report / "mine")]) == 0
    assert [(runs / f).stat().st_mtime_ns for f in ("hover/results.csv", "hover_analysis.json")] == before
    assert (report / "rep" / "report.json").read_text() == table


@pytest.mark.slow
@pytest.mark.xdist_group("report")
def test_the_report_with_a_sweep_shows_fig_9(tmp_path, report, hawkmoth_fmus):
    """The report's own runs are the first report's (reused, as an unchanged scenario's are)."""
    import shutil

    from tests.support import scenario_copy
    build = str(hawkmoth_fmus["bet"].parent)
    shutil.copytree(report / "rep" / "runs", tmp_path / "rep" / "runs")
    for name in ("hover", "hover_bilateral_explicit"):
        scenario_copy(tmp_path, name, **{"wingbeats = 25": "wingbeats = 2"}).rename(tmp_path / f"{name}.toml")
    (tmp_path / "s.toml").write_text('base = "hover.toml"\ncompare = "hover_bilateral_explicit.toml"\n'
                                     '[sweep]\nmode = "one-at-a-time"\n[sweep.parameters]\n'
                                     '"kinematics.alpha0" = ["48.75 deg", "60 deg"]\n')
    assert main(["--build-dir", build, "sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "sw"),
                 "--workers", "1"]) == 0
    assert main(["--build-dir", build, "report", "--out", str(tmp_path / "rep"), "--sweep", str(tmp_path / "sw")]) == 0
    text = (tmp_path / "rep" / "report.html").read_text()
    assert "paper Fig. 9" in text
    page = Page()
    page.feed(text)
    assert len(page.images) >= 12 and page.external == []


def test_a_changed_scenario_is_run_again_not_reused(tmp_path, hawkmoth_fmus):
    """Issue 25: with rho in hover.toml changed from 1.2 to 0.6 the report showed the old run's
    |Q_1| = 4.972; a run is reused only while its scenario's identity (file, wing, tables, FMU
    source) is unchanged."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.paper_report import scenario_run
    from tests.support import scenario_copy
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    scenario_copy(tmp_path, "hover", **{"wingbeats = 25": "wingbeats = 2"}).rename(tmp_path / "hover.toml")
    first = scenario_run("hover", tmp_path / "rep", library, True, tmp_path)[1]
    again = scenario_run("hover", tmp_path / "rep", library, True, tmp_path)[1]
    assert again == first                                                   # reused: the same run
    (tmp_path / "hover.toml").write_text((tmp_path / "hover.toml").read_text().replace("rho = 1.2", "rho = 0.6"))
    changed = scenario_run("hover", tmp_path / "rep", library, True, tmp_path)[1]
    Q = lambda s: s["harmonics"]["aero.Q[1]"]["orders"]["1"]["magnitude"]   # noqa: E731
    assert changed["identity"] != first["identity"]
    assert Q(changed) == pytest.approx(Q(first) / 2, rel=1e-9)             # one-way loads scale with rho


def test_the_reports_analysis_is_reused_only_for_the_same_scenario(tmp_path, hawkmoth_fmus):
    """The report's harmonic balance, Floquet and reference of hover are kept beside its runs and
    reused while the scenario's identity is unchanged: with rho changed they are worked out anew."""
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.paper_report import hover_analysis
    from tests.support import scenario_copy
    library = FlapFsiLibrary(hawkmoth_fmus["bet"].parent)
    scenario_copy(tmp_path, "hover", **{"wingbeats = 25": "wingbeats = 3"}).rename(tmp_path / "hover.toml")
    first = hover_analysis(tmp_path / "rep", library, True, tmp_path)
    kept = tmp_path / "rep" / "runs" / "hover_analysis.json"
    stamp = kept.stat().st_mtime_ns
    assert hover_analysis(tmp_path / "rep", library, True, tmp_path) == first and kept.stat().st_mtime_ns == stamp
    (tmp_path / "hover.toml").write_text((tmp_path / "hover.toml").read_text().replace("rho = 1.2", "rho = 0.6"))
    changed = hover_analysis(tmp_path / "rep", library, True, tmp_path)
    td = lambda a: a["modes"]["1"]["time_domain"]["1"]["magnitude"]           # noqa: E731
    assert td(changed) != td(first) and kept.stat().st_mtime_ns != stamp
    kept.write_text("{not json")                                             # a damaged file: worked out again
    assert hover_analysis(tmp_path / "rep", library, True, tmp_path) == changed
