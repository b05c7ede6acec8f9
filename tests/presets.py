"""The two shipped presets, loaded once for every test module."""
from linear_engine import EngineParams

#: Eq. 3 as printed (x_s = 0.0225 m, x_m = 0.0275 m, lam* = 1.0404..., bounds 0.25 .. 4).
EQ3 = EngineParams.from_preset("paper-eq3")
#: p_l at the left bottom dead centre (x_m = 0.03186 m, lam* = 1.461...).
BDC = EngineParams.from_preset("paper-bdc")
