"""Simulation of a plant with noise, and the input signals of experiments."""
from sysid.sim.excitation import Excitation, EXCITATION_KINDS, make_excitation
from sysid.sim.plant import PlantSimulator, psd_sqrt, simulate, SimulationResult

__all__ = ['EXCITATION_KINDS', 'Excitation', 'PlantSimulator', 'SimulationResult',
           'make_excitation', 'psd_sqrt', 'simulate']
