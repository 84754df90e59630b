"""
Progress lines on a terminal only, never with --json or when piped (issue 24, item 3).

The fit printed its ``[ 30 %] delay search ...`` lines to stderr whatever stderr was; a
script piping the output got them mixed with its errors.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from sysid.cli import _progress, main

BAG = Path(__file__).resolve().parents[2] / 'bags' / 'fopdt_prbs'


@pytest.fixture
def terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_progress, '_on_terminal', lambda: True)


def test_fit_shows_progress_on_a_terminal(terminal: None,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['fit', str(BAG)]) == 0
    err = capsys.readouterr().err
    assert '[ 30 %] delay search' in err and '[100 %] validation' in err


def test_fit_shows_none_with_json_or_piped(terminal: None,
                                           capsys: pytest.CaptureFixture[str],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    assert main(['fit', str(BAG), '--json']) == 0
    assert '%]' not in capsys.readouterr().err
    monkeypatch.setattr(_progress, '_on_terminal', lambda: False)  # piped
    assert main(['fit', str(BAG)]) == 0
    assert capsys.readouterr().err == ''
