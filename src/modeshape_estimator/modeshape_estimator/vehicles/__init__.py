"""
Two-axle test vehicles: contact-point response of each wheel, road cancelled, mode shapes.

:mod:`.contact` removes the vehicle's own dynamics (known model) from its body and axle
accelerometers, giving the road plus the bridge under each wheel; :mod:`.two_axle` cancels
the road with the residual of the front and the rear wheel on one wheel path
(:mod:`modeshape_estimator.shapes.residual`) and returns the mode shapes; or fits the
bridge's modes, driven by the wheel forces measured through the vehicle model, to both
wheels at once (:mod:`.model_fit` on :mod:`.modal_model`, ``method='model'``): shapes,
unloaded and loaded frequencies, per-mode trust. No rclpy here.
"""
from .contact import (as_two_axle, AxleParams, body_from_axles, body_point_acceleration,
                      static_wheel_loads_n, TwoAxleParams, wheel_contact_acceleration,
                      wheel_forces_n)
from .model_fit import fit_modes, ModeFit, WheelRecord
from .two_axle import (estimate_two_axle, streams_from_simulation, TwoAxleEstimate,
                       WheelStreams)

__all__ = ['as_two_axle', 'AxleParams', 'body_from_axles', 'body_point_acceleration',
           'estimate_two_axle',
           'fit_modes', 'ModeFit', 'static_wheel_loads_n', 'streams_from_simulation',
           'TwoAxleEstimate', 'TwoAxleParams', 'wheel_contact_acceleration', 'wheel_forces_n',
           'WheelRecord', 'WheelStreams']
