"""Long bag reads report progress: log records in the library, lines on stderr in the CLI."""
from __future__ import annotations

from pathlib import Path

import pytest

from sysid.bag import progress
from sysid.cli import _progress, main

BAG = Path(__file__).resolve().parents[2] / 'bags' / 'fopdt_prbs'


@pytest.fixture
def eager(monkeypatch: pytest.MonkeyPatch) -> None:
    # Report from the first message on, as a read over 2 s would, on a terminal.
    monkeypatch.setattr(_progress, '_on_terminal', lambda: True)
    monkeypatch.setattr(progress, 'AFTER_S', 0.0)
    monkeypatch.setattr(progress, 'EVERY_S', 0.0)
    monkeypatch.setattr(progress, '_CHECK_EVERY', 1)


def test_cli_prints_progress_of_a_long_read(eager: None, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    # A copy without its summary: read record by record (the path that is slow on big bags).
    data = next(BAG.glob('*.mcap')).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) * 3 // 4])
    assert main(['info', str(cut)]) == 0
    err = capsys.readouterr().err
    assert f'sysid: reading {cut}: ' in err and 'messages' in err


def test_short_reads_say_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['info', str(BAG)]) == 0
    assert 'sysid: reading' not in capsys.readouterr().err


def test_piped_reads_say_nothing(eager: None, monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(_progress, '_on_terminal', lambda: False)
    assert main(['info', str(BAG)]) == 0
    assert 'sysid: reading' not in capsys.readouterr().err
