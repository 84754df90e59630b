"""Simulation of a plant with noise, and the input signals of experiments."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.sim.excitation import Excitation, EXCITATION_KINDS, make_excitation
    from sysid.sim.plant import PlantSimulator, psd_sqrt, simulate, SimulationResult

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'Excitation': 'sysid.sim.excitation',
    'EXCITATION_KINDS': 'sysid.sim.excitation',
    'make_excitation': 'sysid.sim.excitation',
    'PlantSimulator': 'sysid.sim.plant',
    'psd_sqrt': 'sysid.sim.plant',
    'simulate': 'sysid.sim.plant',
    'SimulationResult': 'sysid.sim.plant',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = ['EXCITATION_KINDS', 'Excitation', 'PlantSimulator', 'SimulationResult',
           'make_excitation', 'psd_sqrt', 'simulate']
