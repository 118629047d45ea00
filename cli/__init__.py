"""The ``hybrid-planner`` command: the one package above the library, the service and the benchmarks."""
