"""
The step fit: the bridge's free vibration with amplitude steps at traffic events.

``model`` (one mode's data, design and refinement), ``kernel`` (its compiled inner loop),
``search`` (the step times, jointly over the modes). The front door is
:mod:`modeshape_estimator.events`.
"""
