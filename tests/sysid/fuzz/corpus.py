"""
The regression corpus: fuzz cases that once failed, kept as small files made by code.

Each area's module ``regressions_*.py`` beside this one defines ``CASES``, a list of
:class:`Case`: a name and a function that writes the case's files into a folder and returns
the ``sysid`` command line to run on them. ``python tests/sysid/fuzz/corpus.py DIR`` writes
every case into DIR (one folder each, with ``argv.txt``) to look at or to replay by hand;
``test_regressions.py`` runs each under the fuzz contract.
"""
from __future__ import annotations

from dataclasses import dataclass
import importlib
from pathlib import Path
import sys
from typing import Callable

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Case:
    """One regression case: ``write(folder)`` makes its files and returns its argv."""

    name: str
    write: Callable[[Path], list[str]]
    #: Text the one error line must contain (empty: any clean outcome).
    expect: str = ''


def all_cases() -> list[Case]:
    """Every case of every ``regressions_*.py`` module, in a stable order."""
    if str(HERE) not in sys.path:
        sys.path.insert(0, str(HERE))
    cases: list[Case] = []
    for path in sorted(HERE.glob('regressions_*.py')):
        cases += importlib.import_module(path.stem).CASES
    return cases


def write_all(target: Path) -> None:
    """Write every case into its own folder below ``target``."""
    for case in all_cases():
        folder = target / case.name
        folder.mkdir(parents=True, exist_ok=True)
        argv = case.write(folder)
        (folder / 'argv.txt').write_text(' '.join(argv) + '\n')
        print(f'{case.name}: sysid {" ".join(argv)}')


if __name__ == '__main__':
    if len(sys.argv) != 2:
        sys.exit('usage: corpus.py DIR')
    write_all(Path(sys.argv[1]))
