"""granudisp: Taylor–Aris shear dispersion in dense granular flows (Christov & Stone 2014).

>>> import granudisp
>>> scene = granudisp.scenario_from_dict({
...     "material": {"d": "10 cm", "chi": 0.04},
...     "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "10 km", "profile": {"shape": "bagnold"}},
...     "diffusivity": {"model": "savage-dai"}})
>>> result = granudisp.estimate(scene)
>>> round(result.enhancement * 55, 12), result.regime
(3.0, 'taylor')

The names are imported on first use (PEP 562), so ``granudisp --help`` loads neither numpy
nor pydantic.
"""

from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "estimate": "pipeline", "run": "pipeline", "Result": "model", "Scene": "model", "SceneColumns": "model",
    "ColumnResults": "model", "EstimateError": "model", "ScenarioError": "model",
    "load_scenario": "scenario", "scenario_from_dict": "scenario",
    "load_uncertain_scenario": "scenario", "run_uncertainty": "uncertainty",
    "sweep": "sweeps", "run_batch": "sweeps", "BatchError": "batch", "json_schema": "scenario",
}
__all__ = sorted(_EXPORTS)


def __dir__():
    """The public API (``__all__``) and the module's own names, without importing anything."""
    return sorted({*__all__, *globals()} - {"import_module"})


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'granudisp' has no attribute {name!r}")
