"""Every result bit for bit what it was before issue 48's refactoring (tests/frozen.py)."""
import json

import pytest

from tests.frozen import FROZEN, compute


@pytest.mark.slow
def test_every_result_is_what_it_was_before_the_refactoring(tmp_path):
    frozen = json.loads(FROZEN.read_text())
    now = json.loads(json.dumps(compute(tmp_path / "work", tmp_path / "build"), sort_keys=True))
    for part in sorted(frozen):
        if isinstance(frozen[part], dict):
            for key in sorted(frozen[part]):
                assert now[part].get(key) == frozen[part][key], f"{part}.{key} changed"
        else:
            assert now[part] == frozen[part], f"{part} changed"
    assert sorted(now) == sorted(frozen)
