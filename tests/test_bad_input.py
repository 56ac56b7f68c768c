"""Every bad input of ``tests/bad_input_table.py`` at every entry point gets exit status 2 and one line
naming the value, without a traceback; docs/BAD_INPUT.md shows exactly these answers."""

from __future__ import annotations

from pathlib import Path

import bad_input_table
import pytest

CASES = bad_input_table.CASES


@pytest.fixture(scope="module")
def answered(tmp_path_factory: pytest.TempPathFactory) -> list:
    """Every case with its answer (about 10 s for all of them: they run in this process)."""
    return bad_input_table.answers(tmp_path_factory.mktemp("bad_input"))


@pytest.mark.parametrize("index", range(len(CASES)), ids=[f"{c.entry} {' '.join(c.args)}" for c in CASES])
def test_bad_input_gets_one_line_naming_it(index: int, answered: list) -> None:
    case, answer = answered[index]
    assert not answer.traceback, answer
    assert answer.code == case.code, answer
    if case.code == 2:
        assert len(answer.lines) == 1 and ": error: " in answer.line, answer
    else:  # skipped with a warning, and the run goes on
        assert [line for line in answer.lines if ": error: " in line] == [], answer
        assert any(": warning: " in line for line in answer.lines), answer
    assert case.names in answer.line, answer


def test_the_documented_table_is_what_the_code_answers(answered: list) -> None:
    doc = Path(bad_input_table.DOC).read_text()
    assert bad_input_table.documented_rows(doc) == bad_input_table.table(answered), (
        "docs/BAD_INPUT.md is stale: python tests/bad_input_table.py"
    )
