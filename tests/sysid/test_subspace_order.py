"""Subspace order chosen like the polynomial orders, with the table (issue 21 item 4)."""
from __future__ import annotations

import numpy as np
from scipy import signal as sps

from sysid.ident.order_selection import select_subspace_order


def two_resonances(seed: int = 2, n: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """A 4th-order plant: a large resonance (|p| 0.97, 0.15 rad) and a small one (0.9, 1.1)."""
    rng = np.random.default_rng(seed)
    u = rng.choice([-1.0, 1.0], n)
    parts = []
    for radius, angle in ((0.97, 0.15), (0.9, 1.1)):
        pole = radius * np.exp(1j * angle)
        parts.append(sps.lfilter([0.0, 1.0], np.real(np.poly([pole, np.conj(pole)])), u))
    y = parts[0] + 0.6 * parts[1]
    return u - u.mean(), y - y.mean() + 0.05 * np.std(parts[0]) * rng.standard_normal(n)


def test_fourth_order_plant_the_singular_values_call_second_order(figures: list[str]) -> None:
    u, y = two_resonances()
    selection = select_subspace_order(u, y, dt=1.0, max_order=8, criterion='fit')
    fits = {c.orders['n']: c.fit_percent for c in selection.candidates}
    figures.append(f'two resonances: singular values give n = {selection.by_singular_values}; '
                   'validation fit by order: ' + ', '.join(f'{n}: {f:.2f} %'
                                                           for n, f in fits.items()))
    assert selection.by_singular_values == 2
    assert selection.candidates[selection.chosen].orders == {'n': 4}
    assert selection.model.order == 4 and fits[4] > fits[2] + 1.5
    assert [c.orders['n'] for c in selection.candidates] == list(range(1, 9))


def test_aic_without_a_validation_part_beats_the_singular_values() -> None:
    u, y = two_resonances()
    selection = select_subspace_order(u, y, dt=1.0, max_order=8, criterion='aic',
                                      validation_fraction=0.0)
    assert selection.model.order >= 4
    assert all(np.isnan(c.fit_percent) for c in selection.candidates)
