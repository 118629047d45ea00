"""Safety beyond the paper's fixed distance: ISO/TS 15066 separation, predicted occupancy, the adaptive mode.

Modules: :mod:`~planner.safety.separation` (the protective separation distance S_p and the
body-to-person distances it is compared with), :mod:`~planner.safety.prediction` (where a
tracked obstacle can be within a horizon), :mod:`~planner.safety.adaptive` (the adaptive
mode's speed limit, hysteresis and inflation, built on the two).
"""
