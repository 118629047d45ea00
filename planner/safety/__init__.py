"""Safety beyond the paper's fixed distance: ISO/TS 15066 separation, predicted occupancy, the adaptive mode.

Modules: :mod:`~planner.safety.protective` (the protective separation distance S_p and its
constants), :mod:`~planner.safety.cores` (obstacles as convex cores),
:mod:`~planner.safety.approach` (an obstacle's approach speed v_h),
:mod:`~planner.safety.directed` (the robot's directed speed v_r and its omnidirectional bound),
:mod:`~planner.safety.separation` (S_p per obstacle for the current motion; re-exports the
names above), :mod:`~planner.safety.prediction` (where a tracked obstacle can be within a
horizon), :mod:`~planner.safety.adaptive` (the adaptive mode's speed limit, hysteresis and
inflation, built on them).
"""
