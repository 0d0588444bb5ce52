"""Vehicle models from the scenario YAML: registry, validation, round trips, scenarios."""
import numpy as np
import pytest

from bridge_sim.errors import ConfigError, ScenarioError
from bridge_sim.scenario import list_scenarios, load_scenario, Scenario
from bridge_sim.vehicle import VehicleTrain
from bridge_sim.vehicles import (registered_models, TwoAxleVehicle, vehicle_from_dict,
                                 VehicleModel)

DEMO = ('van', 'van_joints', 'truck', 'truck_joints', 'paper_joints')
TARGETS = ('truck_rough_a', 'truck_rough_b', 'truck_8ms', 'van_rough_a_4ms', 'van_rough_b_4ms',
           'van_8ms')


def test_models_are_registered_by_name():
    assert {'train', 'sprung_mass', 'two_axle'} <= set(registered_models())
    single = vehicle_from_dict({'model': 'sprung_mass', 'mass_kg': 1000.0,
                                'stiffness_n_m': 170e3})
    assert single == VehicleTrain.single(1000.0, 170e3)
    assert vehicle_from_dict({'mass_kg': 1000.0, 'stiffness_n_m': 170e3}) == single
    with pytest.raises(ConfigError, match="vehicle.model='tricycle'.*two_axle"):
        vehicle_from_dict({'model': 'tricycle'})


@pytest.mark.parametrize('name', DEMO + TARGETS)
def test_named_scenarios_load_and_round_trip(name):
    assert name in list_scenarios()
    sc = load_scenario(name)
    assert isinstance(sc.vehicle, VehicleModel)
    assert Scenario.from_yaml(sc.to_yaml()) == sc
    assert sc.bridge.length_m == 30.0
    if name.endswith('joints'):
        assert [b.x_m for b in sc.joints.resolve([0.0, 30.0])] == [0.0, 30.0]
        assert sc.joints.height_m == 0.01


def test_truck_and_van_are_what_their_yaml_says():
    truck, van = load_scenario('truck').vehicle, load_scenario('van').vehicle
    assert truck.total_mass_kg == 12000.0 and truck.wheelbase_m == 4.0
    assert van.total_mass_kg == 2300.0 and van.wheelbase_m == 3.0
    # Soft van: body modes 1-1.5 Hz, axle hop near 10 Hz (Gillespie's ranges).
    f = van.frequencies_hz()
    assert 1.0 < f[0] < f[1] < 1.5 and 8.0 < f[2] < f[3] < 11.0
    names = [s.name for s in truck.sensors()]
    assert names == ['body_front', 'body_rear', 'axle_front', 'axle_rear']


AXLE = {'position_m': 2.0, 'mass_kg': 1000.0, 'suspension_stiffness_n_m': 1e6,
        'tyre_stiffness_n_m': 1e6}


@pytest.mark.parametrize('change, match', [
    ({'body_mass_kg': 0.0}, 'vehicle.body_mass_kg=0.0 is outside'),
    ({'axles': [AXLE]}, 'at least two axles'),
    ({'axles': [AXLE, AXLE]}, 'must decrease strictly'),
    ({'axles': [AXLE, {**AXLE, 'position_m': -2.0, 'tyre_stiffness_n_m': -1.0}]},
     'tyre_stiffness_n_m=-1.0'),
    ({'axles': [AXLE, {**AXLE, 'position_m': -2.0, 'spring': 1.0}]}, 'unknown key'),
    ({'accelerometers': [{'name': 'a', 'on': 'axle', 'axle': 2}]}, 'axle=2 is outside'),
    ({'accelerometers': [{'name': 'a', 'on': 'roof'}]}, 'must be body or axle'),
    ({'accelerometers': [{'name': 'a', 'on': 'body'}, {'name': 'a', 'on': 'body'}]},
     'must be unique'),
])
def test_bad_two_axle_vehicles_are_named(change, match):
    d = {'model': 'two_axle', 'body_mass_kg': 1e4, 'pitch_inertia_kg_m2': 2e4,
         'axles': [AXLE, {**AXLE, 'position_m': -2.0}], **change}
    with pytest.raises(ConfigError, match=match):
        vehicle_from_dict(d)


def test_yaml_on_key_and_relative_accelerometer_positions(tmp_path):
    """``on: body`` is a YAML 1.1 boolean key; it is still read as the mount."""
    text = load_scenario('truck').to_yaml().replace("'on':", 'on:')
    assert 'on: body' in text
    (tmp_path / 't.yaml').write_text(text)
    veh = load_scenario(str(tmp_path / 't.yaml')).vehicle
    assert isinstance(veh, TwoAxleVehicle)
    assert [s.offset_m for s in veh.sensors()] == [0.0, 4.0, 0.0, 4.0]


def test_train_accelerometers_sit_on_a_sprung_mass():
    veh = vehicle_from_dict({'axles': [{'mass_kg': 1.0, 'stiffness_n_m': 1.0}] * 2,
                             'offsets_m': [0.0, 3.0],
                             'accelerometers': [{'name': 'rear', 'on': 'body', 'axle': 1}]})
    (s,) = veh.sensors()
    assert s.name == 'rear' and s.offset_m == 3.0 and np.array_equal(s.row, [0.0, 1.0])
    with pytest.raises(ConfigError, match='no axle mass'):
        vehicle_from_dict({'mass_kg': 1.0, 'stiffness_n_m': 1.0,
                           'accelerometers': [{'name': 'a', 'on': 'axle'}]})


def test_scenario_override_with_a_two_axle_vehicle_keeps_other_settings():
    sc = load_scenario('paper_2ms', vehicle=load_scenario('van').vehicle.to_dict(),
                       joints={'height_m': 0.005})
    assert isinstance(sc.vehicle, TwoAxleVehicle) and sc.joints.height_m == 0.005
    with pytest.raises(ScenarioError, match='unknown scenario override'):
        load_scenario('truck', wheels=3)
