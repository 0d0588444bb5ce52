"""
Shape methods: signed mode shapes of one passage from coarse bridge frequencies.

Each method is one module that registers a callable (:func:`register`); the estimator's
``method`` parameter, its description and the dispatch of
:func:`modeshape_estimator.pipeline.estimate` read the registry (:func:`names`,
:func:`describe`, :func:`get`). The methods differ in the signal they demodulate (the
body acceleration, the contact-point acceleration of :mod:`.contact`, the residual of two
sprung masses of :mod:`.residual`), in how they demodulate it (the paper's envelope,
the chainage regression of :mod:`.regression`, the force model of :mod:`.force_model`)
and in the corrections applied after (:mod:`.corrections`). :mod:`.fusion` averages the
shapes of several passages.

To add a method: write ``shapes/<name>.py`` with a function decorated by
``@register('<name>', summary=..., description=...)`` and import it below.

Nothing here imports rclpy or the simulator.
"""
from .inputs import as_vehicle, passage_from_arrays, sensor_passage, VehicleParams
from .registry import (describe, get, ModeShapes, names, RawShapes, register, run,
                       ShapeMethod, ShapeRequest)
# the methods, in the order of the parameter's choices (one import line per module)
from . import corrections  # noqa: F401,I100 - registers paper, speed, amplification
from . import contact  # noqa: F401 - registers contact
from . import regression  # noqa: F401 - registers contact_ls
from . import residual  # noqa: F401 - registers residual_ls
from . import force_model  # noqa: F401 - registers contact_fm, residual_fm

__all__ = ['as_vehicle', 'describe', 'get', 'ModeShapes', 'names', 'passage_from_arrays',
           'RawShapes', 'register', 'run', 'sensor_passage', 'ShapeMethod', 'ShapeRequest',
           'VehicleParams']
