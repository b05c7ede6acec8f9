"""EngineParams: every validation rule, replace, from_dict/from_toml, the presets."""
from __future__ import annotations

import math

import pytest

from linear_engine import DEFAULT_PRESET, PRESETS, EngineParams, ParameterError
from presets import EQ3, BDC

KEYS = EngineParams.keys()


def check_error(exc: ParameterError, key: str, value, rule_words: str) -> None:
    """The error names the key, the value and the rule (in .key/.value/.rule and the text)."""
    msg = str(exc)
    assert exc.key == key
    if isinstance(value, float) and math.isnan(value):
        assert isinstance(exc.value, float) and math.isnan(exc.value)
    else:
        assert exc.value == value and type(exc.value) is type(value)
    assert rule_words in exc.rule
    assert msg.startswith(f"{key} = {value!r}: ")
    assert rule_words in msg


# -- the rules ---------------------------------------------------------------------
# (key, bad value, words of the rule); each on the paper-eq3 preset
# (x_s = 0.0225, x_m = 0.0275, lam_min = 0.25, lam_max = 4).
VIOLATIONS = [
    *[(k, v, "must be > 0") for k in ("b_l", "p_l", "p_r", "x_s", "m_s") for v in (0.0, -1.0)],
    *[(k, v, "must be >= 0") for k in ("q_in", "f_f", "c_e") for v in (-1e-12, -5.0)],
    ("n", 1.0, "must be > 1"),
    ("n", 0.5, "must be > 1"),
    ("x_m", 0.0225, "must be > x_s"),
    ("x_m", 0.01, "must be > x_s"),
    ("x0", 0.0225, "-x_m < x0 < x_s"),
    ("x0", 0.025, "-x_m < x0 < x_s"),
    ("x0", -0.0275, "-x_m < x0 < x_s"),
    ("x0", -0.1, "-x_m < x0 < x_s"),
    ("p_l_at", 0.0275, "-x_m < p_l_at < x_m"),
    ("p_l_at", -0.0275, "-x_m < p_l_at < x_m"),
    ("p_r_at", 0.0275, "-x_m < p_r_at < x_m"),
    ("p_r_at", -0.03, "-x_m < p_r_at < x_m"),
    ("lam_min", 0.0, "must be > 0"),
    ("lam_min", -0.5, "must be > 0"),
    ("lam_max", 0.25, "must be > lam_min"),
    ("lam_max", 0.1, "must be > lam_min"),
]


@pytest.mark.parametrize("key, value, rule", VIOLATIONS)
def test_rule_violation_raises(key, value, rule):
    with pytest.raises(ParameterError) as info:
        EQ3.replace(**{key: value})
    check_error(info.value, key, value, rule)


def test_lam_min_equal_lam_max_reported_on_lam_max():
    with pytest.raises(ParameterError) as info:
        EQ3.replace(lam_min=4.0)
    check_error(info.value, "lam_max", 4.0, "must be > lam_min = 4.0")


@pytest.mark.parametrize("key, value, rule", VIOLATIONS)
def test_rule_violation_in_constructor(key, value, rule):
    values = EQ3.to_dict() | {key: value}
    with pytest.raises(ParameterError) as info:
        EngineParams(**values)
    check_error(info.value, key, value, rule)


def test_rule_message_names_the_other_parameter():
    with pytest.raises(ParameterError) as info:
        EQ3.replace(x_m=0.02)
    assert "x_s = 0.0225" in str(info.value)
    with pytest.raises(ParameterError) as info:
        EQ3.replace(x0=0.03)
    assert "x_m = 0.0275" in str(info.value) and "x_s = 0.0225" in str(info.value)


# Values just inside each boundary are accepted.
BOUNDARY_OK = [
    ("q_in", 0.0), ("f_f", 0.0), ("c_e", 0.0),
    ("n", 1.0 + 1e-9),
    ("x_m", 0.0225 + 1e-12),
    ("x0", 0.0225 - 1e-12), ("x0", -0.0275 + 1e-12), ("x0", 0.0),
    ("p_l_at", 0.0275 - 1e-12), ("p_l_at", -0.0275 + 1e-12),
    ("p_r_at", 0.0275 - 1e-12), ("p_r_at", -0.0275 + 1e-12),
    ("lam_min", 1e-12), ("lam_max", 0.25 + 1e-12),
    *[(k, 1e-300) for k in ("b_l", "p_l", "p_r", "m_s")],
]


@pytest.mark.parametrize("key, value", BOUNDARY_OK)
def test_boundary_value_accepted(key, value):
    p = EQ3.replace(**{key: value})
    assert getattr(p, key) == value


def test_x_s_boundary_against_x_m_and_x0():
    # x_s must stay > x0 and < x_m: with x0 = -x_s it is tied to the preset.
    assert EQ3.replace(x_s=0.025, x0=-0.0225).x_s == 0.025
    with pytest.raises(ParameterError) as info:
        EQ3.replace(x_s=0.0275)
    check_error(info.value, "x_m", 0.0275, "must be > x_s")


NOT_FINITE_OR_NOT_NUMBER = [
    (math.nan, "must be a finite number"),
    (math.inf, "must be a finite number"),
    (-math.inf, "must be a finite number"),
    ("0.05", "must be a number"),
    ("abc", "must be a number"),
    (True, "must be a number"),
    (False, "must be a number"),
    (None, "must be a number"),
    ([0.05], "must be a number"),
    (1 + 0j, "must be a number"),
]


@pytest.mark.parametrize("key", KEYS)
@pytest.mark.parametrize("value, rule", NOT_FINITE_OR_NOT_NUMBER)
def test_every_key_rejects_non_numbers(key, value, rule):
    if value is None and key in ("x_mr", "n_r"):      # None: unset, follows x_m / n
        assert EQ3.replace(**{key: None}) == EQ3
        return
    with pytest.raises(ParameterError) as info:
        EQ3.replace(**{key: value})
    e = info.value
    assert e.key == key
    assert e.rule == rule
    assert str(e).startswith(f"{key} = {value!r}: ")
    if isinstance(value, float) and math.isnan(value):
        assert math.isnan(e.value)
    else:
        assert e.value is value


def test_integers_are_accepted_and_stored_as_float():
    p = EQ3.replace(f_f=100, p_l=225000)
    assert p.f_f == 100.0 and type(p.f_f) is float
    assert all(type(v) is float for v in p.to_dict().values())


def test_parameter_error_is_value_error():
    assert issubclass(ParameterError, ValueError)
    e = ParameterError("x_m", 0.01, "must be > x_s")
    assert (e.key, e.value, e.rule) == ("x_m", 0.01, "must be > x_s")
    assert str(e) == "x_m = 0.01: must be > x_s"


# -- frozen, replace ------------------------------------------------------------------
def test_frozen():
    with pytest.raises(AttributeError):
        EQ3.x_m = 0.03  # type: ignore[misc]


def test_replace_returns_validated_copy_and_leaves_original():
    before = EQ3.to_dict()
    q = EQ3.replace(x_m=0.03, f_f=50.0)
    assert (q.x_m, q.f_f) == (0.03, 50.0)
    assert EQ3.to_dict() == before
    assert q.to_dict() == before | {"x_m": 0.03, "f_f": 50.0}
    with pytest.raises(ParameterError):
        EQ3.replace(x_m=0.01)
    assert EQ3.to_dict() == before


def test_replace_sees_the_final_set():
    # x_s = 0.03 alone breaks x_m > x_s; together with x_m = 0.04 it holds.
    with pytest.raises(ParameterError):
        EQ3.replace(x_s=0.03)
    q = EQ3.replace(x_s=0.03, x_m=0.04)
    assert (q.x_s, q.x_m) == (0.03, 0.04)


def test_replace_no_changes_equal():
    assert EQ3.replace() == EQ3


@pytest.mark.parametrize("build", [
    lambda: EQ3.replace(bore=0.05),
    lambda: EngineParams.from_dict({"bore": 0.05}, base="paper-eq3"),
    lambda: EngineParams.from_dict({"bore": 0.05}, base=EQ3),
], ids=["replace", "from_dict-name", "from_dict-params"])
def test_unknown_key_lists_valid_keys(build):
    with pytest.raises(ParameterError) as info:
        build()
    e = info.value
    assert e.key == "bore" and e.value == 0.05
    assert "unknown key" in e.rule
    for k in KEYS:
        assert k in str(e)


# -- from_dict ------------------------------------------------------------------------
def test_from_dict_without_base_needs_every_key():
    assert EngineParams.from_dict(EQ3.to_dict()) == EQ3
    values = EQ3.to_dict()
    del values["m_s"]
    with pytest.raises(ParameterError) as info:
        EngineParams.from_dict(values)
    assert info.value.key == "m_s" and "required" in info.value.rule


def test_from_dict_over_base():
    p = EngineParams.from_dict({"x_m": 0.03}, base="paper-bdc")
    assert p == BDC.replace(x_m=0.03)


def test_to_dict_roundtrip():
    d = BDC.to_dict()
    assert list(d) == [k for k in KEYS if getattr(BDC, k) is not None]   # unset x_mr, n_r absent
    assert EngineParams(**d) == BDC


# -- from_toml ------------------------------------------------------------------------
def test_from_toml_subset_over_preset_name(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("# a comment\nx_m = 0.03   # m\nf_f = 50\n")
    p = EngineParams.from_toml(f, base="paper-eq3")
    assert p == EQ3.replace(x_m=0.03, f_f=50.0)
    assert EngineParams.from_toml(str(f)) == p          # default base is paper-eq3


def test_from_toml_over_params_object(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("c_e = 20.0\n")
    assert EngineParams.from_toml(f, base=BDC) == BDC.replace(c_e=20.0)


def test_from_toml_empty_file_is_base(tmp_path):
    f = tmp_path / "empty.toml"
    f.write_text("")
    assert EngineParams.from_toml(f, base="paper-bdc") == BDC


def test_from_toml_full_file_without_base(tmp_path):
    f = tmp_path / "full.toml"
    f.write_text("".join(f"{k} = {v!r}\n" for k, v in BDC.to_dict().items()))
    assert EngineParams.from_toml(f, base=None) == BDC


def test_from_toml_unknown_key(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("x_m = 0.03\nstroke = 0.045\n")
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(f, base="paper-eq3")
    e = info.value
    assert e.key == "stroke" and e.value == 0.045
    assert "unknown key" in str(e) and all(k in str(e) for k in KEYS)


def test_from_toml_rule_violation(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("x_m = 0.02\n")
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(f, base="paper-eq3")
    check_error(info.value, "x_m", 0.02, "must be > x_s")


def test_from_toml_string_value(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('x_m = "0.03"\n')
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(f, base="paper-eq3")
    check_error(info.value, "x_m", "0.03", "must be a number")


@pytest.mark.parametrize("text", ["x_m = \n", "x_m 0.03\n", "x_m = 0.03\nx_m = 0.04\n", "[x\n"])
def test_from_toml_malformed(tmp_path, text):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(f, base="paper-eq3")
    e = info.value
    assert e.key == "file" and e.value == str(f)
    assert "valid TOML" in e.rule and str(f) in str(e)


@pytest.mark.parametrize("text, key", [
    ("[engine]\nx_m = 0.03\n", "engine"),
    ("x_m = 0.03\n[geometry]\nb_l = 0.05\n", "geometry"),
    ("x_m = { value = 0.03 }\n", "x_m"),
])
def test_from_toml_table_rejected(tmp_path, text, key):
    f = tmp_path / "nested.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(f, base="paper-eq3")
    e = info.value
    assert e.key == key and isinstance(e.value, dict)
    assert "flat" in e.rule


def test_from_toml_missing_file(tmp_path):
    f = tmp_path / "nope.toml"
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(f, base="paper-eq3")
    e = info.value
    assert e.key == "file" and e.value == str(f)
    assert "readable file" in e.rule and str(f) in str(e)


def test_from_toml_directory(tmp_path):
    with pytest.raises(ParameterError) as info:
        EngineParams.from_toml(tmp_path, base="paper-eq3")
    assert info.value.key == "file"


# -- presets ------------------------------------------------------------------------------
def test_preset_names():
    assert set(PRESETS) >= {"paper-eq3", "paper-bdc"}
    assert DEFAULT_PRESET == "paper-eq3"
    assert EngineParams.from_preset() == EQ3


def test_unknown_preset():
    with pytest.raises(ParameterError) as info:
        EngineParams.from_preset("paper")
    e = info.value
    assert e.key == "preset" and e.value == "paper"
    assert all(name in e.rule for name in PRESETS)


# docs/model.md, "Keys" (paper values and defaults) and docs/reference.md (paper-bdc).
PAPER = dict(b_l=0.05, p_l=225000.0, p_r=120000.0, q_in=18.0, x_s=0.0225, n=1.33,
             m_s=2.0, f_f=0.0, c_e=0.0)


@pytest.mark.parametrize("name, expected", [
    ("paper-eq3", PAPER | dict(x_m=0.0275, x0=-0.0225, p_l_at=0.0, p_r_at=-0.0225)),
    ("paper-bdc", PAPER | dict(x_m=0.03186, x0=-0.0225, p_l_at=0.0225, p_r_at=-0.0225)),
])
def test_preset_values(name, expected):
    p = EngineParams.from_preset(name)
    for key, value in expected.items():
        assert getattr(p, key) == value, key
    assert 0 < p.lam_min < 1.04 < 1.461 < p.lam_max


def test_paper_eq3_compression_ratio_10():
    assert (EQ3.x_m + EQ3.x_s) / (EQ3.x_m - EQ3.x_s) == pytest.approx(10.0)


def test_paper_bdc_p_l_at_is_x_s():
    assert BDC.p_l_at == BDC.x_s == 0.0225
    assert (BDC.x_m + BDC.x_s) / (BDC.x_m - BDC.x_s) == pytest.approx(5.8, abs=0.01)


def test_derived_quantities():
    assert EQ3.area == pytest.approx(math.pi * 0.05 ** 2 / 4)
    assert EQ3.lam_bound == pytest.approx(1.3693, abs=1e-4)
