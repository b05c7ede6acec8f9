"""Engine parameters: a frozen, validated set of SI values.

A parameter set is data. The presets are TOML files in ``presets/``; a user
file sets any subset of the keys over a base preset.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import sys
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["EngineParams", "ParameterError", "PRESETS", "DEFAULT_PRESET", "OPTIONAL_KEYS",
           "kick_head", "kick_index"]

#: Keys that may be unset (None in Python, absent in TOML): they then follow
#: another key at the time of use (``x_mr`` follows ``x_m``, ``n_r`` follows ``n``).
OPTIONAL_KEYS = ("x_mr", "n_r")

DEFAULT_PRESET = "paper-eq3"


class ParameterError(ValueError):
    """A parameter value, key, file or preset that breaks a rule.

    Attributes
    ----------
    key : str
        The offending key (or ``"preset"``, ``"file"``).
    value : object
        The offending value.
    rule : str
        The rule it breaks, in words.
    """

    def __init__(self, key: str, value: Any, rule: str):
        self.key, self.value, self.rule = key, value, rule
        try:
            text = repr(value)
        except RecursionError:      # e.g. a TOML value nested 1000 deep
            text = f"<{type(value).__name__} nested too deeply to print>"
        super().__init__(f"{key} = {text}: {rule}")


@dataclasses.dataclass(frozen=True)
class EngineParams:
    """Parameters of one left-to-right stroke (docs/model.md, "Keys"), SI units.

    Attributes
    ----------
    b_l : float
        Left (combustion) cylinder bore, m. ``> 0``.
    p_l : float
        Left cylinder pressure when the piston stands at ``p_l_at``, Pa. ``> 0``.
    p_r : float
        Kickback cylinder pressure when the piston stands at ``p_r_at``, Pa. ``> 0``.
    q_in : float
        Heat added at constant volume at ``x = -x_s`` per cycle, J. ``>= 0``.
    x_s : float
        Target half-stroke: the turning point sought, m. ``> 0``.
    n : float
        Polytropic (adiabatic) exponent, dimensionless. ``> 1``.
    x_m : float
        Maximum theoretical half-stroke (heads at ``-x_m`` and ``+x_m``), m. ``> x_s``.
    m_s : float
        Translator (moving) mass, kg. ``> 0``.
    x0 : float
        Start position (piston at rest), m. ``-x_m < x0 < x_s``.
    p_l_at : float
        Position at which the left pressure equals ``p_l``, m. ``|p_l_at| < x_m``.
    p_r_at : float
        Position at which the kickback pressure equals ``p_r``, m. ``|p_r_at| < x_m``.
    f_f : float
        Constant friction force, N. ``>= 0``.
    c_e : float
        Generator load coefficient (force ``c_e * v``), N s/m. ``>= 0``.
    lam_min, lam_max : float
        Bounds of the bore scale ``lam = b_r / b_l`` (the paper's Eq. 4),
        dimensionless. ``0 < lam_min < lam_max``.
    c_f : float
        Viscous friction coefficient (force ``c_f * v``, dissipated, not
        electricity), N s/m. ``>= 0``; default 0.
    x_mr : float or None
        Position of the kickback head, m (the kickback pressure is
        ``p_r ((x_mr - p_r_at) / (x_mr - x))^n_r``). ``> x_s`` and
        ``> p_r_at``. None (the default, absent in TOML): ``x_m`` at the
        time of use, so ``replace(x_m=...)`` moves it too.
    n_r : float or None
        Polytropic exponent of the kickback gas, dimensionless. ``> 1``.
        None (the default): ``n`` at the time of use.
    """

    b_l: float
    p_l: float
    p_r: float
    q_in: float
    x_s: float
    n: float
    x_m: float
    m_s: float
    x0: float
    p_l_at: float
    p_r_at: float
    f_f: float
    c_e: float
    lam_min: float
    lam_max: float
    c_f: float = 0.0
    x_mr: float | None = None
    n_r: float | None = None

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None and f.name in OPTIONAL_KEYS:
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ParameterError(f.name, value, "must be a number")
            try:
                finite = math.isfinite(value)
            except OverflowError:       # an int beyond float range (TOML allows any size)
                finite = False
            if not finite:
                raise ParameterError(f.name, value, "must be a finite number")
            object.__setattr__(self, f.name, float(value))
        for key, rule, ok in self._rules():
            if not ok:
                raise ParameterError(key, getattr(self, key), rule)
        check_finite_forces(self, self.lam_max, "lam_max")

    def _rules(self):
        """(key, rule, holds) for every rule; checked in this order."""
        p = self
        yield from ((k, "must be > 0", getattr(p, k) > 0)
                    for k in ("b_l", "p_l", "p_r", "x_s", "m_s"))
        yield from ((k, "must be >= 0", getattr(p, k) >= 0)
                    for k in ("q_in", "f_f", "c_e", "c_f"))
        yield "n", "must be > 1", p.n > 1
        if p.n_r is not None:
            yield "n_r", "must be > 1", p.n_r > 1
        yield "x_m", f"must be > x_s = {p.x_s!r}", p.x_m > p.x_s
        if p.x_mr is not None:
            yield "x_mr", f"must be > x_s = {p.x_s!r}", p.x_mr > p.x_s
        yield "x0", f"must satisfy -x_m < x0 < x_s (x_m = {p.x_m!r}, x_s = {p.x_s!r})", \
            -p.x_m < p.x0 < p.x_s
        yield "p_l_at", f"must satisfy -x_m < p_l_at < x_m (x_m = {p.x_m!r})", \
            -p.x_m < p.p_l_at < p.x_m
        if p.x_mr is None:
            yield "p_r_at", f"must satisfy -x_m < p_r_at < x_m (x_m = {p.x_m!r})", \
                -p.x_m < p.p_r_at < p.x_m
        else:
            yield "p_r_at", f"must satisfy -x_m < p_r_at < x_mr (x_m = {p.x_m!r}, " \
                f"x_mr = {p.x_mr!r})", -p.x_m < p.p_r_at < p.x_mr
        yield "lam_min", "must be > 0", p.lam_min > 0
        yield "lam_max", f"must be > lam_min = {p.lam_min!r}", p.lam_max > p.lam_min

    # -- construction -----------------------------------------------------
    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The parameter keys, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_dict(cls, values: Mapping[str, Any], base: "EngineParams | str | None" = None
                  ) -> "EngineParams":
        """Build from a mapping of keys to values, over ``base`` if given.

        Raises
        ------
        ParameterError
            On an unknown key (the message lists the valid ones), a missing key
            when there is no base, or a value that breaks a rule.
        """
        _check_keys(values)
        if isinstance(base, str):
            base = cls.from_preset(base)
        merged = base.to_dict() if base is not None else {}
        merged.update(values)
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.name not in merged and f.default is dataclasses.MISSING]
        if missing:
            raise ParameterError(missing[0], None, "is required (no base preset given)")
        return cls(**merged)

    @classmethod
    def from_preset(cls, name: str = DEFAULT_PRESET) -> "EngineParams":
        """Load a preset shipped with the package (see ``PRESETS``)."""
        if name not in PRESETS:
            raise ParameterError("preset", name, f"must be one of {', '.join(PRESETS)}")
        text = resources.files(__package__).joinpath("presets", f"{name}.toml").read_text(encoding="utf-8")
        return cls.from_dict(_parse_toml(text, f"preset {name}"))

    @classmethod
    def from_toml(cls, path: str | Path, base: "EngineParams | str | None" = DEFAULT_PRESET
                  ) -> "EngineParams":
        """Load a flat TOML file of ``key = value`` lines over ``base``.

        Parameters
        ----------
        path : str or Path
            The file. Every key is optional; unknown keys are an error.
        base : EngineParams, str or None
            The parameter set (or preset name) the file's keys override.
        """
        return cls.from_dict(read_toml(path), base=base)

    def replace(self, **changes: Any) -> "EngineParams":
        """A validated copy with ``changes`` applied."""
        _check_keys(changes)
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, float]:
        """The parameters as a plain ``{key: float}`` dict, as a TOML file holds them:
        an unset optional key (``x_mr``, ``n_r``: None) is absent."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def resolved(self) -> dict[str, float]:
        """Every key's value in ``keys()`` order, the optional ones resolved
        (``x_mr`` -> ``x_m``, ``n_r`` -> ``n`` when unset): the values the model uses."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # asdict: slower
        d["x_mr"], d["n_r"] = kick_head(self), kick_index(self)
        return d

    # -- derived quantities -------------------------------------------------
    @property
    def area(self) -> float:
        """Left piston area ``pi b_l^2 / 4``, m^2."""
        return math.pi * self.b_l ** 2 / 4.0

    @property
    def lam_bound(self) -> float:
        """``sqrt(p_l / p_r)``, the bound on ``lam*`` of the printed Eq. 3 (docs/reference.md)."""
        return math.sqrt(self.p_l / self.p_r)


#: The largest force (N), load coefficient (N s/m) and power of a length
#: that a parameter set may produce: squares and products of two stay
#: finite in double precision (max ~1.8e308), as the stroke's own arithmetic needs.
MAGNITUDE_MAX = 1e150


def check_finite_forces(p: "EngineParams", lam: float, key: str = "lam") -> None:
    """Raise ParameterError if a force of the stroke at bore scale ``lam`` (at
    ``x0`` or ``x_s``), a power of a length in it, ``c_e``, ``c_f`` or ``f_f``
    exceeds ``MAGNITUDE_MAX`` in magnitude, or the square of the stroke's
    time scale ``m_s x_m / F`` lies below the normal doubles (docs/model.md,
    "Keys"): the model's arithmetic would overflow double precision. Computed in logarithms, so
    the check itself cannot overflow. The key blamed is the one that makes
    the largest factor (``key`` for ``lam``).
    """
    log_max = math.log(MAGNITUDE_MAX)
    n, x_mr, n_r = p.n, kick_head(p), kick_index(p)
    r_key = "x_m" if p.x_mr is None else "x_mr"
    nr_key = "n" if p.n_r is None else "n_r"

    def power(base, base_key, expo=n, small_key=None, expo_key="n"):
        """(key, log of base ** +-expo); a small base is blamed on ``small_key``."""
        lb = math.log(base)
        blame = expo_key if abs(expo) > 10 * abs(lb) else (
            base_key if lb > 0 or small_key is None else small_key)
        return blame, abs(expo * lb)
    log_area = math.log(math.pi / 4) + 2 * math.log(p.b_l)
    checks = [("b_l", 2 * math.log(p.b_l)), (key, 2 * math.log(lam))]
    checks += [(k, math.log(getattr(p, k))) for k in ("c_e", "c_f", "f_f") if getattr(p, k) > 0]
    log_force = -math.inf
    for x, x_key in ((p.x0, "x0"), (p.x_s, "x_s")):
        left = [("b_l", log_area), ("p_l", math.log(p.p_l)),
                power((p.x_m + p.p_l_at) / (p.x_m + x), "p_l_at", small_key=x_key)]
        kick = [(key, 2 * math.log(lam)), ("b_l", log_area), ("p_r", math.log(p.p_r)),
                power((x_mr - p.p_r_at) / (x_mr - x), "p_r_at", n_r, x_key, nr_key)]
        checks += [power(p.x_m + x, "x_m", small_key=x_key), power(p.x_m - x, "x_m", small_key=x_key),
                   power(x_mr - x, r_key, n_r, x_key, nr_key)]
        for term in (left, kick):
            checks.append((max(term, key=lambda t: t[1])[0], sum(t[1] for t in term)))
            log_force = max(log_force, sum(t[1] for t in term))
    # The square of the stroke's time scale, m_s x_m / F, must be a normal double
    # (1e-300 kg still integrates; below the normal range the time scale is 0).
    log_t2 = math.log(p.m_s) + math.log(p.x_m) - log_force
    checks += [power(p.x_m + p.p_l_at, "x_m", small_key="p_l_at"),
               power(x_mr - p.p_r_at, r_key, n_r, "p_r_at", nr_key),
               power(p.x_m - p.x_s, "x_m", n - 1, small_key="x_s")]
    if p.q_in > 0:
        heat = [("q_in", math.log(p.q_in)), power(p.x_m - p.x_s, "x_m", n - 1, "x_s")]
        checks.append((max(heat, key=lambda t: t[1])[0], sum(t[1] for t in heat)))
    for blame, log_value in checks:
        if log_value > log_max:
            value = lam if blame == key else getattr(p, blame)
            raise ParameterError(blame, value, f"too large (or small) for double precision: "
                                 f"with it a force, a load or a power of a length in the "
                                 f"stroke at lam = {lam:g} exceeds {MAGNITUDE_MAX:g} (SI "
                                 "units), where the model's arithmetic overflows")
    if log_t2 < math.log(sys.float_info.min):
        raise ParameterError("m_s", p.m_s, f"too small for double precision: the square of the "
                             f"stroke's time scale m_s x_m / F at lam = {lam:g} is below "
                             f"{sys.float_info.min:.3g} s^2")


def kick_head(p) -> Any:
    """Position of the kickback head, m: ``p.x_mr``, or ``p.x_m`` when unset.

    ``p`` is an EngineParams or the symbolic namespace of ``model.symbolic_params``.
    """
    return p.x_m if p.x_mr is None else p.x_mr


def kick_index(p) -> Any:
    """Polytropic exponent of the kickback gas: ``p.n_r``, or ``p.n`` when unset."""
    return p.n if p.n_r is None else p.n_r


def _shown(key: Any) -> str:
    """A key as the error names it: quoted when it is not a plain name (``''``, ``"x m"``)."""
    return key if isinstance(key, str) and key.isidentifier() else repr(key)


def check_positive(key: str, value) -> None:
    """``value`` is a finite real number > 0, or a ParameterError naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or value <= 0:
        raise ParameterError(key, value, "must be a finite number > 0")


def check_int(key: str, value, low: int = 1) -> None:
    """``value`` is an integer ``>= low``, or a ParameterError naming ``key``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise ParameterError(key, value, f"must be an integer >= {low}")


def _check_keys(values: Mapping[str, Any]) -> None:
    valid = EngineParams.keys()
    for key in values:
        if key not in valid:
            raise ParameterError(_shown(key), values[key], f"unknown key; valid keys: {', '.join(valid)}")


def read_toml(path: str | Path) -> dict[str, Any]:
    """The ``key = value`` items of a flat TOML parameter file (keys not yet checked).

    Raises
    ------
    ParameterError
        With key ``"file"`` for a file that cannot be read or is not flat TOML.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError("file", str(path), f"must be a readable file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ParameterError("file", str(path), "must be UTF-8 text") from None
    return _parse_toml(text, str(path))


def _parse_toml(text: str, where: str) -> dict[str, Any]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("file", where, f"must be valid TOML ({exc})") from None
    except RecursionError:          # tomllib parses nested arrays/tables recursively
        raise ParameterError("file", where, "must be valid TOML (values nested too deeply "
                             "to parse; parameter files hold plain numbers)") from None
    for key, value in data.items():
        if isinstance(value, dict):
            raise ParameterError(_shown(key), value,
                                 "must be a number (parameter files are flat: no tables)")
    return data


PRESETS: tuple[str, ...] = tuple(sorted(
    p.name[: -len(".toml")] for p in resources.files(__package__).joinpath("presets").iterdir()
    if p.name.endswith(".toml")))
