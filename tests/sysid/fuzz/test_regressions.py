"""Every case of the regression corpus (corpus.py) under the fuzz contract."""
from __future__ import annotations

from pathlib import Path

from corpus import all_cases, Case
from harness import assert_clean
import pytest


@pytest.mark.parametrize('case', all_cases(), ids=lambda case: case.name)
def test_regression_case(case: Case, tmp_path: Path) -> None:
    outcome = assert_clean(case.write(tmp_path))
    if case.expect:
        assert case.expect in outcome.err, outcome.err
