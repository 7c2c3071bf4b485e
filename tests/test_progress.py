"""The progress display: a bar on a terminal, nothing off one."""
import io

from flapfsi.progress import progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_nothing_is_written_off_a_terminal():
    stream = io.StringIO()
    with progress("run hover.toml", stream) as update:
        assert update is None
    assert stream.getvalue() == ""


def test_a_bar_on_a_terminal_reaches_the_end():
    stream = Terminal()
    with progress("run hover.toml", stream) as update:
        for k in range(0, 2501, 500):
            update(k, 2500)
    assert "run hover.toml" in stream.getvalue()


def test_the_master_reports_progress_between_steps(tmp_path, hawkmoth_fmus):
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.master import Master
    from flapfsi.orchestrator.scenario import load_scenario
    from tests.support import scenario_copy
    sc = load_scenario(scenario_copy(tmp_path, "hover", **{"wingbeats = 25": "wingbeats = 2"}),
                       FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    seen = []
    Master(sc).run(tmp_path / "run", on_progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (200, 200) and len(seen) == 200 and all(b[0] > a[0] for a, b in zip(seen, seen[1:]))


def test_the_accuracy_study_reports_each_refinement(tmp_path, hawkmoth_fmus):
    from flapfsi.library import FlapFsiLibrary
    from flapfsi.orchestrator.scenario import load_scenario
    from flapfsi.studies.accuracy import convergence_study
    from tests.support import scenario_copy
    sc = load_scenario(scenario_copy(tmp_path, "hover_vacuum", **{"wingbeats = 25": "wingbeats = 2"}),
                       FlapFsiLibrary(hawkmoth_fmus["bet"].parent))
    seen = []
    rows = convergence_study(sc, steps=(25, 50), on_progress=lambda done, total: seen.append((done, total)))
    assert len(rows) == 2 and seen == [(1, 3), (2, 3), (3, 3)]
