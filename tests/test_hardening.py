"""Hostile and malformed input: every case is a SpecError naming the key (or file), fast, never a crash.

Table-driven: file-level cases (encoding, size, YAML structure, special
files), spec-value cases (a mutation of a valid spec), expression cases,
and the same through the CLI (exit 2, the key on stderr, no traceback,
nothing written).
"""

import copy
import os
import threading
import time

import numpy as np
import pytest
import yaml

from qft import limits
from qft.errors import ExpressionError, SpecError
from qft.expr import Expression
from qft.loop import Design
from qft.spec import load, parse
from qft.yamlsafe import load_yaml, read_text_capped, short

GOOD = {
    "qft": 1,
    "name": "t",
    "plant": {"expression": "1/(Iyy*s^2*(km*s + 1))",
              "parameters": {"Iyy": {"nominal": 12.3e-3, "range": ["-25%", "+25%"], "points": 3},
                             "km": {"nominal": 0.1, "range": [0.075, 0.125], "points": 3}}},
    "frequencies": [0.1, 1, 10],
    "specs": [{"type": "stability", "weight": 1.2},
              {"type": "tracking", "lower": "1/(s + 1)", "upper": "2/(s + 1)"},
              {"type": "input_disturbance", "weight": "1.2", "frequencies": [1, 10]}],
    "controller": [{"gain": 1.0}, {"real_zero": 1.0}, {"integrator": 1}],
    "prefilter": "1",
    "realization": {"rolloff": "double_pole", "wf_rad_s": 100.0},
}

GOOD_TEXT = yaml.safe_dump(GOOD)


def fast(fn, seconds=5.0):
    """Run ``fn``; fail if it takes longer than ``seconds`` (it must never block or loop)."""
    t = time.monotonic()
    out = fn()
    assert time.monotonic() - t < seconds
    return out


def problems_of(exc):
    return "\n".join(exc.problems)


# --- the file ---------------------------------------------------------------
def _bomb():
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 10):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return "\n".join(lines) + "\n"


FILE_CASES = [
    ("non_utf8", b"qft: 1\nname: caf\xe9\n", r"spec\.yaml:2:10: the spec file is not valid UTF-8"),
    ("utf16", "qft: 1\n".encode("utf-16"), "UTF-16 \\(or binary\\); save it as UTF-8"),
    ("utf16_no_bom", "qft: 1\n".encode("utf-16-le"), "UTF-16 \\(or binary\\)"),
    ("utf32", "qft: 1\n".encode("utf-32"), "UTF-32"),
    ("binary_nul", b"\x00\x01\x02qft", "NUL bytes"),
    ("alias_bomb", _bomb().encode(), "alias bomb"),
    ("deep_nesting", ("a: " + "[" * 1000 + "]" * 1000 + "\n").encode(), "nested more than 64 levels"),
    ("deep_mapping", ("a: " + "{b: " * 1000 + "1" + "}" * 1000 + "\n").encode(), "nested more than 64 levels"),
    ("duplicate_key", GOOD_TEXT.encode() + b"qft: 1\n", "duplicate key 'qft' \\(first given on line"),
    ("duplicate_nested", b"qft: 1\nplant: {expression: s, expression: s}\n", ":2:.*duplicate key 'expression'"),
    ("bad_yaml", b"qft: [1, 2\n", r"spec\.yaml:2:1: not valid YAML"),
    ("python_tag", b"qft: !!python/object/apply:os.system ['echo hi']\n", "could not determine a constructor"),
    ("huge_int", b"qft: " + b"9" * 5000 + b"\n", r"spec\.yaml:1:6: not a valid value"),
    ("bad_timestamp", b"qft: 2001-13-45\n", "not a valid value"),
    ("not_a_mapping", b"- 1\n- 2\n", "the spec must be a mapping"),
    ("too_big", b"# " + b"x" * (2 << 20) + b"\n", "the limit is 1 MiB"),
]


@pytest.mark.parametrize("name,data,match", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_files_are_spec_errors(tmp_path, name, data, match):
    path = tmp_path / "spec.yaml"
    path.write_bytes(data)
    with pytest.raises(SpecError, match=match):
        fast(lambda: load(path))


def test_utf8_bom_is_fine(tmp_path):
    path = tmp_path / "spec.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD_TEXT.encode())
    problem, _ = load(path)
    assert problem.plant.n_plants == 9     # the nominal is a grid point


def test_directory(tmp_path):
    with pytest.raises(SpecError, match="it is a directory"):
        load(tmp_path)


def test_missing_file(tmp_path):
    with pytest.raises(SpecError, match="cannot read spec file"):
        load(tmp_path / "nope.yaml")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_does_not_block(tmp_path):
    fifo = tmp_path / "spec.yaml"
    os.mkfifo(fifo)
    result = {}

    def target():
        try:
            load(fifo)
        except SpecError as exc:
            result["error"] = str(exc)

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(5.0)
    if t.is_alive():                      # unblock the reader before failing
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        pytest.fail("reading a FIFO blocked")
    assert "FIFO" in result["error"]


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_device():
    with pytest.raises(SpecError, match="it is a device"):
        fast(lambda: load("/dev/zero"))


def test_read_text_capped_limit(tmp_path):
    path = tmp_path / "f.txt"
    path.write_text("abcdef")
    assert read_text_capped(path, max_bytes=6) == "abcdef"
    with pytest.raises(SpecError, match="f.txt: the notes is 6 bytes; the limit is 5 bytes"):
        read_text_capped(path, what="notes", max_bytes=5)


def test_alias_bomb_refused_fast():
    t = time.monotonic()
    with pytest.raises(SpecError, match="alias"):
        load_yaml(_bomb(), "bomb.yaml")
    assert time.monotonic() - t < 1.0


def test_too_many_aliases():
    text = "a: &a 1\nb: [" + ", ".join(["*a"] * (limits.MAX_YAML_ALIASES + 1)) + "]\n"
    with pytest.raises(SpecError, match=f"more than {limits.MAX_YAML_ALIASES} alias uses"):
        load_yaml(text, "x.yaml")


def test_a_few_aliases_and_merge_keys_still_work():
    data = load_yaml("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  y: 3\n", "x.yaml")
    assert data["other"] == {"x": 1, "y": 3}


def test_short_never_builds_huge_text():
    assert len(short("x" * 10**6)) < 100
    assert "digits" in short(10 ** 5000)
    assert len(short(list(range(10**5)))) <= 60
    assert short(1.5) == "1.5"


# --- spec values ------------------------------------------------------------
def at(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


def with_(path, value):
    return lambda d: at(d, path, value)


def many_params(d):
    d["plant"]["expression"] = "*".join(f"(a{i}*s + 1)" for i in range(5)) + "/s^6"
    d["plant"]["parameters"] = {f"a{i}": {"nominal": 1.0, "range": [0.5, 2.0], "points": 20} for i in range(5)}


VALUE_CASES = [
    ("qft_true", with_(("qft",), True), "qft: expected spec format version 1"),
    ("qft_float", with_(("qft",), 1.0), "qft: expected spec format version 1"),
    ("qft_string", with_(("qft",), "1"), "qft:"),
    ("name_long", with_(("name",), "n" * 1000), "name: 1000 characters; the limit is 200"),
    ("points_huge", with_(("plant", "parameters", "Iyy", "points"), 1000000000),
     "plant.parameters.Iyy.points: expected a whole number from 1 to 1000"),
    ("points_text_1e9", with_(("plant", "parameters", "Iyy", "points"), "1e9"),
     "plant.parameters.Iyy.points: .*YAML 1.1 reads 1e9 as text"),
    ("points_float", with_(("plant", "parameters", "Iyy", "points"), 2.5), "plant.parameters.Iyy.points"),
    ("too_many_plants", many_params, r"plant.parameters: the plant set would have 3.2e\+06 plants"),
    ("nominal_overflow", lambda d: at(d, ("plant", "parameters", "Iyy"),
                                      {"nominal": 1.5e308, "range": ["-25%", "+25%"], "points": 2}),
     "plant.parameters.Iyy.range\\[1\\]: '\\+25%' of the nominal 1.5e\\+308 overflows"),
    # 1.25e308 is still finite: the plant's coefficients are then too large, named with the parameter values
    ("nominal_huge", lambda d: at(d, ("plant", "parameters", "Iyy"),
                                  {"nominal": 1e308, "range": ["-25%", "+25%"], "points": 2}),
     "plant.expression: a coefficient of the rational form is 1.*\\(at Iyy = 1e\\+308, km = 0.1\\)"),
    ("plant_underflows", with_(("plant", "expression"), "1e-300/(Iyy*s^2*(km*s + 1))*1e-300"),
     "plant.expression: the plant is zero at the design frequency omega = 0.1 rad/s for Iyy = 0.0123"),
    ("range_width_overflow", lambda d: at(d, ("plant", "parameters", "Iyy"),
                                          {"nominal": 0.0, "range": [-1.7e308, 1.7e308], "points": 3}),
     "plant.parameters.Iyy.range: the width"),
    ("range_huge_int", with_(("plant", "parameters", "Iyy", "range"), [1, 10 ** 400]),
     "plant.parameters.Iyy.range\\[1\\]: expected a finite number, got an integer of about"),
    ("nominal_inf", with_(("plant", "parameters", "Iyy", "nominal"), float("inf")), "plant.parameters.Iyy.nominal"),
    ("nominal_text_exp", with_(("plant", "parameters", "Iyy", "nominal"), "1e-3"),
     "plant.parameters.Iyy.nominal: .*write 1.0e3"),
    ("percent_unicode_digits", with_(("plant", "parameters", "Iyy", "range"), ["-٢٥%", "+25%"]),
     "plant.parameters.Iyy.range\\[0\\]"),
    ("param_name_unicode", lambda d: d["plant"]["parameters"].update({"Iyy٣": {"nominal": 1}}),
     "plant.parameters.'Iyy٣': a parameter name must be an identifier"),
    ("param_non_string_key", lambda d: d["plant"]["parameters"].update({1: {"nominal": 1}}),
     "plant.parameters.1: a parameter name must be an identifier"),
    ("plant_zero_at_freq", lambda d: (at(d, ("plant", "expression"), "(s^2 + km*100)/(Iyy*s^4)"),
                                      at(d, ("plant", "parameters", "km"), {"nominal": 0.01})),
     "plant.expression: the plant is zero at the design frequency omega = 1 rad/s for Iyy = 0.0123, km = 0.01"),
    ("plant_division_by_zero", lambda d: (at(d, ("plant", "expression"), "1/(Iyy*s^2*(km*s + km))"),
                                          at(d, ("plant", "parameters", "km"),
                                             {"nominal": 0.1, "range": [0.0, 0.2], "points": 3})),
     "plant.expression: division by zero .*\\(at Iyy = 0.00\\d+, km = 0\\)"),
    ("plant_infinite", with_(("plant", "expression"), "1/(Iyy*s^2*(km*s + 1)) * 1e300 * 1e300/Iyy"),
     "plant.expression"),
    ("too_many_frequencies", with_(("frequencies",), list(np.arange(1, 300) * 1.0)),
     "frequencies: 299 frequencies; the limit is 200"),
    ("frequency_huge", with_(("frequencies",), [1, 1e12]), "frequencies\\[1\\]: must be within \\[1e-06, 1e\\+09\\]"),
    ("frequency_tiny", with_(("frequencies",), [1e-9, 1]), "frequencies\\[0\\]: must be within"),
    ("frequency_nan", with_(("frequencies",), [float("nan"), 1]), "frequencies\\[0\\]: expected a finite number"),
    ("too_many_specs", with_(("specs",), [{"type": "stability", "weight": 1.2}] * 51),
     "specs: 51 specs; the limit is 50"),
    ("spec_type_list", with_(("specs", 0, "type"), ["stability"]), "specs\\[0\\].type"),
    ("weight_long", with_(("specs", 0, "weight"), "1+" * 6000 + "1"), "specs\\[0\\].weight: the expression has 12001"),
    ("weight_deep", with_(("specs", 0, "weight"), "(" * 100000 + "1" + ")" * 100000),
     "specs\\[0\\].weight: the expression has"),
    ("weight_deep_short", with_(("specs", 0, "weight"), "(" * 1000 + "1" + ")" * 1000),
     "specs\\[0\\].weight: nested more than 100 levels"),
    ("weight_power", with_(("specs", 0, "weight"), "s^1000000"), "specs\\[0\\].weight: the power 1e\\+06 is too large"),
    ("weight_tower", with_(("specs", 0, "weight"), "10^10^10"), "specs\\[0\\].weight: 10\\^1e\\+10 overflows"),
    ("weight_1e400", with_(("specs", 0, "weight"), "1e400"), "specs\\[0\\].weight: the number '1e400' is too large"),
    ("weight_exp", with_(("specs", 0, "weight"), "exp(1000)"), "specs\\[0\\].weight: exp\\(1000\\) overflows"),
    ("weight_nan", with_(("specs", 0, "weight"), "s^(1e400-1e400)"), "specs\\[0\\].weight: the number '1e400'"),
    ("weight_unicode_digit", with_(("specs", 0, "weight"), "٣*s"),
     "specs\\[0\\].weight: unexpected character '٣' \\(U\\+0663\\)"),
    ("weight_inf_number", with_(("specs", 0, "weight"), float("inf")), "specs\\[0\\].weight: expected a finite"),
    ("weight_huge_int", with_(("specs", 0, "weight"), 10 ** 5000), "specs\\[0\\].weight: the number is too large"),
    ("tracking_zero", with_(("specs", 1, "lower"), "0*s"), "specs\\[1\\]: lower or upper is infinite or zero"),
    ("controller_unicode", with_(("controller",), "1+1/s\u200b"), "controller: unexpected character .*U\\+200B"),
    ("free_extreme", with_(("controller",), [{"gain": 1.0}, {"real_zero": {"free": [1e-300, 1e300]}}]),
     "controller\\[1\\].real_zero: free range must lie within \\[1e-12, 1e\\+12\\]"),
    ("free_inf", with_(("controller",), [{"real_zero": {"free": [1, float("inf")]}}]),
     "controller\\[0\\].real_zero: free range must be"),
    ("free_huge_int", with_(("controller",), [{"real_zero": {"free": [1, 10 ** 400]}}]),
     "controller\\[0\\].real_zero: free range must be"),
    ("element_huge_int", with_(("controller",), [{"gain": 10 ** 400}]), "controller\\[0\\].gain: expected a finite"),
    ("element_order", with_(("controller",), [{"integrator": 1000000}]),
     "controller\\[0\\].integrator: expected a whole number from 1 to 64"),
    ("element_tiny_corner", with_(("controller",), [{"real_zero": 1e-300}]), "controller\\[0\\].real_zero: must lie"),
    ("element_kind_list", with_(("controller",), [{"gain": 1}, {"real_zero": 1, "real_pole": 2}]), "controller\\[1\\]"),
    ("too_many_elements", with_(("controller",), [{"gain": 1.0}] * 101), "controller: 101 elements"),
    ("wf_inf", with_(("realization", "wf_rad_s"), float("inf")), "realization.wf_rad_s: expected a finite number"),
    ("wf_huge", with_(("realization", "wf_rad_s"), 1e10), "realization.wf_rad_s: must be within"),
    ("vehicle_inf", with_(("vehicle",), {"arm_length_m": float("inf"), "kT": 1e-5, "max_thrust_n": 5}),
     "vehicle.arm_length_m: expected a finite number"),
    ("vehicle_overflow", with_(("vehicle",), {"arm_length_m": 0.2, "kT": 1e300, "max_motor_speed_rad_s": 1e300}),
     "vehicle.max_motor_speed_rad_s: kT \\* speed\\^2 overflows"),
    ("long_unknown_key", lambda d: d.update({"k" * 10000: 1}), "unknown key"),
]


@pytest.mark.parametrize("name,mutate,match", VALUE_CASES, ids=[c[0] for c in VALUE_CASES])
def test_bad_values_name_the_key(name, mutate, match):
    data = copy.deepcopy(GOOD)
    mutate(data)
    with pytest.raises(SpecError) as info:
        fast(lambda: parse(data))
    text = problems_of(info.value)
    assert __import__("re").search(match, text), text
    assert len(text) < 5000          # no value is quoted whole


def test_good_spec_passes():
    problem, design = parse(copy.deepcopy(GOOD))
    assert problem.plant.n_plants == 9     # the nominal is a grid point
    assert design.controller is not None


@pytest.mark.slow
def test_ten_thousand_plants_pass_parse():
    data = copy.deepcopy(GOOD)
    data["plant"]["parameters"]["Iyy"]["points"] = 100
    data["plant"]["parameters"]["km"]["points"] = 100
    problem, _ = parse(data)
    assert problem.plant.n_plants == 10001


# --- expressions --------------------------------------------------------------
EXPR_CASES = [
    ("(" * 100000 + "s" + ")" * 100000, "the expression has 200001 characters; the limit is 10000"),
    ("(" * 1000 + "s" + ")" * 1000, "nested more than 100 levels"),
    ("-" * 1000 + "s", "nested more than 100 levels"),
    ("2^" * 500 + "2", "nested more than 100 levels"),
    ("s^1000000", "the power 1e\\+06 is too large"),
    ("(s+1)^(10^10)", "the power 1e\\+10 is too large"),
    ("s^64^64", "too large"),
    ("10^10^10", "overflows"),
    ("1e400", "the number '1e400' is too large"),
    ("exp(1000)", "exp\\(1000\\) overflows"),
    ("s^(1e400-1e400)", "too large"),
    ("(-8)^(1/3)", "not a real number"),
    ("٣*s", "unexpected character '٣' \\(U\\+0663\\)"),
    ("1٣", "U\\+0663"),
    ("s\x00", "U\\+0000"),
    ("0^-1", "division by zero"),
    ("1/0", "division by zero"),
    ("1/(s - s)", "division by zero"),
    ("exp(s^2)", "exp\\(\\) must be a constant or a dead time"),
    ("exp(2*s)", "dead time tau >= 0 s, got tau = \\(-2\\)"),
    ("1e300*s*1e300", "overflows"),
    ("(s+1)^64*(s+1)^64*(s+1)^64*(s+1)^64", "degree 256, above the limit 200"),
    ("((s+1)^60)^60", "degree"),
    ("*".join(["s"] * 250), "degree 201"),
    ("s^0.5", "constant integer exponent"),
    ("x*s", "unknown name"),
    ("1e200*(1 + 1/s)", "a coefficient of the rational form is 1e\\+200, above 1e\\+100"),
]


@pytest.mark.parametrize("text,match", EXPR_CASES, ids=[f"e{i}" for i in range(len(EXPR_CASES))])
def test_bad_expressions(text, match):
    with pytest.raises(ExpressionError, match=match):
        fast(lambda: Expression.parse(text, allowed_names=()).rational(), 2.0)


@pytest.mark.parametrize("text,match", EXPR_CASES[:14], ids=[f"c{i}" for i in range(14)])
def test_bad_controller_option_names_the_option(text, match):
    with pytest.raises(SpecError) as info:
        Design().with_filters(controller=text)
    assert info.value.problems[0].startswith("--controller: ")
    with pytest.raises(SpecError) as info:
        Design().with_filters(prefilter=text)
    assert info.value.problems[0].startswith("--prefilter: ")


def test_long_sums_stay_shallow():
    # a 3000-term sum is one chain node: evaluation and conversion do not recurse per term
    e = Expression.parse("+".join(["s"] * 3000))
    assert e.freqresp(np.array([1.0]))[0] == 3000j
    np.testing.assert_allclose(e.rational().num, [3000.0, 0.0])


def test_folding_keeps_results_exact():
    e = Expression.parse("2*3/7*s + 1e-3^2 - (-2)^3")
    assert complex(e.evaluate(1.0)) == 2 * 3 / 7 * 1.0 + 1e-3 ** 2 - (-2) ** 3
    assert Expression.parse("2^0.5").rational().value == 2 ** 0.5


def test_evaluate_overflow_is_inf_not_an_exception():
    e = Expression.parse("k^40 * s", allowed_names=["k"])
    assert np.isinf(e.evaluate(1.0, {"k": 1e10})).all()
    assert np.isinf(Expression.parse("1/(s - 1)").evaluate(1.0)).all()


# --- work limits ------------------------------------------------------------
def test_work_estimate_accepts_ten_thousand_plants():
    assert limits.estimate_work(10001, 10, 361).peak_bytes < limits.MAX_WORK_BYTES
    limits.check_work(10001, 10, 361)
    limits.check_work(10001, 10, None, 1000)


def test_work_estimate_refuses_with_the_numbers():
    # the blocked bound engine's memory does not grow with the plants; its time does
    with pytest.raises(SpecError, match=r"the bounds would take ~7\.2e\+10 evaluations \(100001 plants x 200 "
                                         r"frequencies x 3601 phases\), about 24 min here; the limit is 1e\+10"):
        limits.check_work(100001, 200, 3601)
    with pytest.raises(SpecError, match="the check would need"):
        limits.check_work(10001, 10, None, 10 ** 6)
    with pytest.raises(SpecError, match=r"tracking bounds \(plant pairs\) would take"):
        limits.check_work(10001, 10, 36001, hull_vertices_estimate=20, tracking=True)
    # the 10^4-plant problems of the speed-at-scale work are accepted, within 2 GB
    for tracking in (False, True):
        work = limits.check_work(10001, 10, 361, hull_vertices_estimate=25, tracking=tracking)
        assert work.peak_bytes < limits.MAX_WORK_BYTES / 4


@pytest.mark.slow
def test_compute_bounds_and_check_design_refuse_big_work():
    from qft.bounds import compute_bounds
    from qft.check import check_design

    data = copy.deepcopy(GOOD)
    data["plant"]["parameters"]["Iyy"]["points"] = 100
    data["plant"]["parameters"]["km"]["points"] = 100
    problem, design = parse(data)
    with pytest.raises(SpecError, match=r"tracking bounds \(plant pairs\) would take"):
        fast(lambda: compute_bounds(problem, 0.01))
    with pytest.raises(SpecError, match="the check would need"):
        fast(lambda: check_design(problem, Design(controller=Expression.parse("1 + 1/s")), points=10 ** 6))


# --- through the CLI ----------------------------------------------------------
CLI_CASES = [
    ("utf16", "qft: 1\n".encode("utf-16"), "UTF-16"),
    ("alias_bomb", _bomb().encode(), "alias bomb"),
    ("deep", ("a: " + "[" * 1000 + "]" * 1000 + "\n").encode(), "nested more than 64"),
    ("duplicate", GOOD_TEXT.encode() + b"name: again\n", "duplicate key 'name'"),
    ("qft_true", GOOD_TEXT.replace("qft: 1", "qft: true").encode(), "qft: expected spec format version 1"),
    ("points_1e9", GOOD_TEXT.replace("points: 3", "points: 1e9", 1).encode(), "points: expected a whole number"),
    ("wf_inf", GOOD_TEXT.replace("wf_rad_s: 100.0", "wf_rad_s: .inf").encode(), "realization.wf_rad_s"),
    ("free_range", GOOD_TEXT.replace("real_zero: 1.0", "real_zero: {free: [1.0e-300, 1.0e+300]}").encode(),
     "controller\\[1\\].real_zero: free range must lie within"),
    ("weight", GOOD_TEXT.replace("weight: 1.2", "weight: s^1000000", 1).encode(), "specs\\[0\\].weight"),
    ("huge_coefficients", GOOD_TEXT.replace("expression: 1/(Iyy*s^2*(km*s + 1))",
                                            "expression: 1.0e+200/(Iyy*s^2*(km*s + 1))").encode(),
     "plant.expression: a coefficient of the rational form"),
    ("too_big", b"#" * (2 << 20), "the limit is 1 MiB"),
]


@pytest.mark.parametrize("name,data,match", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_cli_check_and_design_exit_2(tmp_path, capsys, name, data, match):
    from qft_cli.main import run

    path = tmp_path / "spec.yaml"
    path.write_bytes(data)
    assert fast(lambda: run(["check", str(path)]), 20) == 2
    captured = capsys.readouterr()
    assert __import__("re").search(match, captured.err), captured.err
    assert "Traceback" not in captured.out + captured.err
    out = tmp_path / "out"
    assert fast(lambda: run(["design", str(path), "--out", str(out)]), 20) == 2
    captured = capsys.readouterr()
    assert __import__("re").search(match, captured.err), captured.err
    assert "Traceback" not in captured.out + captured.err
    assert not out.exists()


def test_cli_controller_option(tmp_path, capsys):
    from qft_cli.main import run

    path = tmp_path / "spec.yaml"
    path.write_text(GOOD_TEXT)
    assert run(["check", str(path), "--controller", "٣*s"]) == 2
    err = capsys.readouterr().err
    assert "--controller: unexpected character '٣' (U+0663)" in err
    assert "Traceback" not in err


def test_cli_directory_and_fifo(tmp_path, capsys):
    from qft_cli.main import run

    assert run(["check", str(tmp_path)]) == 2
    assert "Traceback" not in capsys.readouterr().err
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "fifo.yaml"
        os.mkfifo(fifo)
        assert fast(lambda: run(["check", str(fifo)])) == 2
        assert "FIFO" in capsys.readouterr().err


@pytest.mark.slow
def test_ten_thousand_plants_bounds_stay_under_the_memory_limit():
    # 10^4 plants, every spec type of GOOD including tracking, 1 deg: accepted, and the blocked
    # engine's traced peak stays far below the 2 GB limit (measured ~0.3 GB RSS for the pitch spec)
    import tracemalloc

    from qft.bounds import compute_bounds

    data = copy.deepcopy(GOOD)
    data["plant"]["parameters"]["Iyy"]["points"] = 100
    data["plant"]["parameters"]["km"]["points"] = 100
    problem, _ = parse(data)
    assert problem.plant.n_plants == 10001
    tracemalloc.start()
    b = compute_bounds(problem, 1.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert b.lo_db.size > 0 and peak < 1.0e9
