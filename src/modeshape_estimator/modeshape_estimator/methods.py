"""
The estimation methods beyond the seed paper, under one name (a front door).

The methods live in :mod:`modeshape_estimator.shapes`, one module per method, registered
by name; :func:`~modeshape_estimator.pipeline.estimate` dispatches to them through
``EstimatorConfig.method`` and :func:`~modeshape_estimator.pipeline.estimate_shapes` runs
one from given coarse frequencies. This module gathers their public names for code that
imports ``modeshape_estimator.methods``. The studies that score them on simulated drives
are in ``driveby_studies.methods_study``.
"""
from .pipeline import apply_method, estimate_shapes, paper_pipeline
from .reference import paper_mac
from .shapes import ModeShapes, passage_from_arrays, VehicleParams
from .shapes.contact import contact_acceleration, contact_transfer
from .shapes.corrections import (amplification_factor, correct_amplification, correct_speed,
                                 speed_parameter, speed_ratio_factor)
from .shapes.force_model_fit import force_model_shape, ForceModelFit
from .shapes.fusion import fuse_shapes, FusedShape
from .shapes.inputs import as_vehicle
from .shapes.regression import Component, regression_components
from .shapes.residual import recommend_spacing, residual_signal, spacing_factor

__all__ = ['Component', 'ForceModelFit', 'FusedShape', 'ModeShapes', 'VehicleParams',
           'amplification_factor', 'apply_method', 'as_vehicle', 'contact_acceleration',
           'contact_transfer', 'correct_amplification', 'correct_speed', 'estimate_shapes',
           'force_model_shape', 'fuse_shapes', 'paper_mac', 'paper_pipeline',
           'passage_from_arrays', 'recommend_spacing', 'regression_components',
           'residual_signal', 'spacing_factor', 'speed_parameter', 'speed_ratio_factor']
