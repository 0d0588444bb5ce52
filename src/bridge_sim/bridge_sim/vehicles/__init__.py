"""
Test-vehicle models that the coupled integrator drives, selected by ``vehicle.model``.

``train`` / ``sprung_mass`` (:class:`VehicleTrain`, the paper's sprung mass and trains of
them) and ``two_axle`` (:class:`TwoAxleVehicle`). A new model is one module that
subclasses :class:`VehicleModel`, registers itself with :func:`register` and is imported
here.
"""
from bridge_sim.vehicles.base import (AccelerometerSpec, ground_stiffness, register,
                                      registered_models, SensorSpec, vehicle_from_dict,
                                      VehicleMatrices, VehicleModel)
from bridge_sim.vehicles.sprung_mass import sprung_mass_matrices, SprungMass
from bridge_sim.vehicles.train import VehicleTrain
from bridge_sim.vehicles.two_axle import Axle, TwoAxleVehicle

__all__ = ['AccelerometerSpec', 'Axle', 'ground_stiffness', 'register', 'registered_models',
           'SensorSpec', 'sprung_mass_matrices', 'SprungMass', 'TwoAxleVehicle',
           'vehicle_from_dict', 'VehicleMatrices', 'VehicleModel', 'VehicleTrain']
