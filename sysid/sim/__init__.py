"""Simulation of a plant with noise, and the input signals of experiments."""
from sysid.sim.excitation import (
                                  crest_factor,
                                  Excitation,
                                  EXCITATION_KINDS,
                                  make_excitation,
                                  prbs_design,
                                  PrbsDesign,
                                  schroeder_phases,
)
from sysid.sim.plant import PlantSimulator, psd_sqrt, simulate, SimulationResult

__all__ = ['EXCITATION_KINDS', 'Excitation', 'PlantSimulator', 'PrbsDesign', 'SimulationResult',
           'crest_factor', 'make_excitation', 'prbs_design', 'psd_sqrt', 'schroeder_phases',
           'simulate']
