"""linear_engine: the kickback bore scale of a free-piston linear generator.

The public API lives here; see design.md section 6.
"""
from .params import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError

__all__ = ["EngineParams", "ParameterError", "PRESETS", "DEFAULT_PRESET"]
__version__ = "0.1.0"
