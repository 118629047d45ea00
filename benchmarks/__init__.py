"""The benchmark suites behind ``hybrid-planner bench`` and the baselines they compare against: evaluation, not library."""
