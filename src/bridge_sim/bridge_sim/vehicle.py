"""
Vehicles: the paper's sprung mass and a train of sprung masses (front door).

The models live in :mod:`bridge_sim.vehicles`; this module keeps the import path of the
sprung-mass classes.
"""
from bridge_sim.vehicles import SprungMass, VehicleTrain

__all__ = ['SprungMass', 'VehicleTrain']
