"""Fuzzing the parameter-file loader: it only ever returns a valid EngineParams
or raises ParameterError (never TypeError, OverflowError, RecursionError, ...).

Documents: lines of valid and unknown keys with valid, out-of-range and
wrongly typed TOML values (floats with nan/inf, huge integers, booleans,
strings, dates, arrays, inline tables, tables), random junk lines, random
text and random bytes.
"""
from __future__ import annotations

import json
import math
import os
import tempfile

from hypothesis import given, settings
from hypothesis import strategies as st

import linear_engine as le
from linear_engine import EngineParams, ParameterError

KEYS = EngineParams.keys()
BASE = EngineParams.from_preset("paper-eq3")


def examples(share: float) -> int:
    return max(3, round(settings.default.max_examples * share))


def toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(toml_float),
    # near each key's preset value, so that many documents are valid
    st.sampled_from(list(BASE.to_dict().values())).flatmap(
        lambda v: st.floats(v - abs(v) - 0.01, v + abs(v) + 0.01)).map(toml_float),
    st.integers(-10 ** 30, 10 ** 30).map(str),
    st.sampled_from(["1" + "0" * 400, "-1" + "0" * 400, "0x1F", "0o17", "0b101", "1_000",
                     "+0.0", "-0.0", "1e308", "1e309", "5e-324", "true", "false",
                     "1979-05-27", "07:32:00", "1979-05-27T07:32:00Z"]),
    st.text(max_size=20).map(lambda s: json.dumps(s)),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=3).map(lambda xs: "[" + ", ".join(xs) + "]"),
    st.lists(st.tuples(st.sampled_from(["a", "b", "x_m"]), inner), max_size=2).map(
        lambda kv: "{" + ", ".join(f"{k} = {v}" for k, v in dict(kv).items()) + "}")),
    max_leaves=6)
keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(KEYS).map(lambda k: f'"{k}"'),
                 st.from_regex(r"[A-Za-z_][A-Za-z0-9_\-]{0,12}", fullmatch=True),
                 st.sampled_from(["a.b", "x_m.value", '"x m"', "''", "[engine]", "[[runs]]"]))
junk = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=30)
lines = st.one_of(st.tuples(keys, values).map(lambda kv: f"{kv[0]} = {kv[1]}"),
                  st.tuples(keys, values).map(lambda kv: f"{kv[0]}={kv[1]}  # a comment"),
                  junk, st.just(""), st.just("# only a comment"))
documents = st.one_of(st.lists(lines, max_size=8).map("\n".join),
                      st.text(max_size=200))


def load(data: bytes | str, base):
    fd, path = tempfile.mkstemp(suffix=".toml")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
        return EngineParams.from_toml(path, base=base)
    finally:
        os.unlink(path)


def check(data, base):
    try:
        p = load(data, base)
    except ParameterError as exc:
        assert isinstance(exc.key, str) and exc.key and isinstance(exc.rule, str) and exc.rule
        assert str(exc).startswith(f"{exc.key} = ")
        return None
    # Only ever a valid parameter set: finite floats that pass every rule again.
    assert isinstance(p, EngineParams)
    assert all(type(v) is float and math.isfinite(v) for v in p.to_dict().values())
    assert EngineParams(**p.to_dict()) == p
    return p


@settings(max_examples=examples(3.0))
@given(documents, st.sampled_from(["paper-eq3", "paper-bdc", None]))
def test_loader_returns_valid_params_or_parameter_error(text, base):
    p = check(text, base)
    if p is not None and base is not None:
        # Every key the file does not set comes from the base preset.
        import tomllib
        given_keys = set(tomllib.loads(text))
        base_p = EngineParams.from_preset(base)
        for k in KEYS:
            if k not in given_keys:
                assert getattr(p, k) == getattr(base_p, k), k


@settings(max_examples=examples(1.0))
@given(st.binary(max_size=200), st.sampled_from(["paper-eq3", None]))
def test_loader_on_random_bytes(data, base):
    check(data, base)


@settings(max_examples=examples(1.0))
@given(st.dictionaries(st.sampled_from(KEYS), st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 400, 10 ** 400)),
    max_size=len(KEYS)))
def test_loader_on_every_key_with_any_number(values):
    """Numbers only, valid keys only: loaded exactly when every rule holds."""
    text = "".join(f"{k} = {toml_float(v) if isinstance(v, float) else v}\n" for k, v in values.items())
    p = check(text, "paper-eq3")
    if p is not None:
        for k, v in values.items():
            assert getattr(p, k) == float(v)
    else:
        # A ParameterError: some value is not finite or some rule fails on the merged set.
        merged = BASE.to_dict() | values
        try:
            EngineParams(**merged)
        except ParameterError:
            pass
        else:
            raise AssertionError(f"rejected a valid set: {values!r}")


def test_deep_nesting_is_a_parameter_error(tmp_path):
    # tomllib parses nested values recursively: 1000 deep used to raise RecursionError,
    # a dotted key 5000 deep failed in repr; a TOML integer beyond float range, OverflowError.
    for text in ("x_m = " + "[" * 1000 + "]" * 1000, "a" + ".a" * 5000 + " = 1",
                 "x_m = 1" + "0" * 400):
        f = tmp_path / "deep.toml"
        f.write_text(text + "\n")
        try:
            le.EngineParams.from_toml(f)
        except ParameterError as exc:
            assert exc.key in ("file", "a", "x_m"), exc
        else:
            raise AssertionError(text[:40])
