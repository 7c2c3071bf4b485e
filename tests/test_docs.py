"""The documentation's parameter table says what the FMUs declare."""
import math
import re

import fmpy

from tests.support import REPO

ROLE_FILES = {"kinematics": "kinematics", "bet": "bet", "structure": "structure", "table": "table"}


def documented_ranges():
    text = (REPO / "docs" / "scenarios.md").read_text()
    out = {}
    for line in text.splitlines():
        m = re.match(r"^\| (kinematics|bet|structure|table) \| (.+?) \| (Real|Integer|Boolean|String) \| (\w+) \|", line)
        if m:
            for name in re.findall(r"`([^`]+)`", m[2]):
                names = [name.replace("<n>", str(n)) for n in range(2, 9)] if "<n>" in name else [name]
                for one in names:
                    out[(m[1], one.replace("[k]", "[1]"))] = (m[3], m[4], line)
    return out


def test_parameter_table_matches_the_model_descriptions(hawkmoth_fmus):
    documented = documented_ranges()
    declared, spanwise = {}, {}
    for role, path in hawkmoth_fmus.items():
        for v in fmpy.read_model_description(str(path)).modelVariables:
            if v.causality == "parameter" and not re.match(r".*\[[2-9]\]$", v.name):
                (spanwise.setdefault(role, {}) if role in ("bet_spanwise", "bet_doubled_lift") else declared)[
                    (role, v.name) if role not in ("bet_spanwise", "bet_doubled_lift") else v.name] = v
    # the spanwise BET and the example model have exactly the BET's parameters (docs/scenarios.md says so)
    assert set(spanwise) == {"bet_spanwise", "bet_doubled_lift"}
    for names in spanwise.values():
        assert {("bet", name) for name in names} == {k for k in declared if k[0] == "bet"}
    assert set(documented) == set(declared)
    for key, (kind, variability, line) in documented.items():
        v = declared[key]
        assert (v.type, v.variability) == (kind, variability), key
        if v.min is not None:
            lo, hi = float(v.min), float(v.max)
            if math.isclose(abs(lo), math.pi) or math.isclose(abs(lo), 2 * math.pi):
                assert ("π" in line) and (("2π" in line) == math.isclose(abs(lo), 2 * math.pi)), key
            else:
                assert f"{lo:g} .. {hi:g}" in line.replace("\u2212", "-"), (key, line)
