"""Simulation of a plant with noise, and the input signals of experiments."""
from typing import TYPE_CHECKING

from sysid._lazy import lazy_getattr

if TYPE_CHECKING:
    from sysid.sim.excitation import (
        AT_END,
        crest_factor,
        Excitation,
        EXCITATION_KINDS,
        make_excitation,
        prbs_design,
        PrbsDesign,
        schroeder_phases,
    )
    from sysid.sim.plant import PlantSimulator, psd_sqrt, simulate, SimulationResult

# Loaded on first use (sysid._lazy): importing one subpackage does not import all.
_EXPORTS = {
    'AT_END': 'sysid.sim.excitation',
    'crest_factor': 'sysid.sim.excitation',
    'Excitation': 'sysid.sim.excitation',
    'EXCITATION_KINDS': 'sysid.sim.excitation',
    'make_excitation': 'sysid.sim.excitation',
    'PlantSimulator': 'sysid.sim.plant',
    'prbs_design': 'sysid.sim.excitation',
    'PrbsDesign': 'sysid.sim.excitation',
    'psd_sqrt': 'sysid.sim.plant',
    'schroeder_phases': 'sysid.sim.excitation',
    'simulate': 'sysid.sim.plant',
    'SimulationResult': 'sysid.sim.plant',
}
__getattr__ = lazy_getattr(__name__, _EXPORTS, globals())

__all__ = [
    'AT_END',
    'EXCITATION_KINDS',
    'Excitation',
    'PlantSimulator',
    'PrbsDesign',
    'SimulationResult',
    'crest_factor',
    'make_excitation',
    'prbs_design',
    'psd_sqrt',
    'schroeder_phases',
    'simulate',
]
