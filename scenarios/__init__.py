"""Scenarios: sessions that combine the simulator and the estimators, and their scores (scenarios.metrics)."""

# Scenario files and the built-in registry (scenarios.spec, scenarios.registry), imported on first
# use so that `import scenarios.metrics` stays light.
_LAZY = {"Scenario": "scenarios.spec", "Criterion": "scenarios.spec", "load_scenario": "scenarios.spec",
         "get_scenario": "scenarios.registry", "scenario_names": "scenarios.registry"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module = importlib.import_module(_LAZY[name])
        return getattr(module, {"get_scenario": "get", "scenario_names": "names"}.get(name, name))
    raise AttributeError(f"module 'scenarios' has no attribute {name!r}")
