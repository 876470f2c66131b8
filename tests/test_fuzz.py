"""Property tests: arbitrary input gives a result or a SpecError / ExpressionError, nothing else, fast."""

import copy

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qft.errors import ExpressionError, SpecError
from qft.expr import Expression
from qft.loop import Design
from qft.spec import load, parse

FUZZ = settings(deadline=2000, max_examples=300, suppress_health_check=[HealthCheck.too_slow])

# expression characters, ASCII and Unicode digits, and a few hostile ones
_ALPHABET = "0123456789.eE+-*/^()s exp" + "٠١٢٣٤٥٦٧٨٩" + "०१२३" + "０１２" + "\u00a0\u200b\x00\t\n" + "xk_"
_TOKENS = st.sampled_from(["s", "1", "2", "10", "1e308", "1e-308", "0", "0.5", "+", "-", "*", "/", "^", "**",
                           "(", ")", "exp(", "-s", "(s+1)", "^64", "^-1", "e400", "٣"])


def _expression_outcome(text):
    try:
        e = Expression.parse(text, allowed_names=())
    except ExpressionError:
        return
    try:
        e.rational()
    except ExpressionError:
        pass
    out = e.freqresp(np.array([1.0]))
    assert out.shape == (1,)


@FUZZ
@given(st.text(max_size=200))
def test_any_text_parses_or_raises_expression_error(text):
    _expression_outcome(text)


@FUZZ
@given(st.text(alphabet=_ALPHABET, max_size=120))
def test_expression_alphabet(text):
    _expression_outcome(text)


@FUZZ
@given(st.lists(_TOKENS, max_size=60).map("".join))
def test_expression_tokens(text):
    _expression_outcome(text)


@FUZZ
@given(st.one_of(st.text(alphabet=_ALPHABET, max_size=80), st.lists(_TOKENS, max_size=40).map("".join)))
def test_controller_option_text(text):
    try:
        Design().with_filters(controller=text, prefilter=text)
    except SpecError as exc:
        assert all(p.startswith(("--controller: ", "--prefilter: ")) for p in exc.problems)


GOOD = {
    "qft": 1,
    "name": "t",
    "plant": {"expression": "k/(s*(tau*s + 1))",
              "parameters": {"k": {"nominal": 1.0, "range": ["-20%", "+20%"], "points": 3},
                             "tau": {"nominal": 0.1, "range": [0.05, 0.2], "points": 2, "spacing": "log"}}},
    "frequencies": [0.1, 1, 10],
    "specs": [{"type": "stability", "weight": 1.2},
              {"type": "tracking", "lower": "1/(s + 1)^2", "upper": "2/(s + 1)"},
              {"type": "control_effort", "weight": "10*(s + 1)/(s + 10)", "frequencies": [1, 10]}],
    "controller": [{"gain": 1.0}, {"real_zero": 1.0}, {"real_pole": {"free": [10, 100]}}],
    "prefilter": "1/(s/5 + 1)",
    "realization": {"rolloff": "first_order", "wf_rad_s": 100.0},
    "vehicle": {"arm_length_m": 0.2, "kT": 1e-5, "max_thrust_n": 5.0},
}

_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=-(10 ** 400), max_value=10 ** 400),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=30),
    st.sampled_from(["-25%", "+1e3%", "1e9", "s", "auto", "log", "linear", "tracking", "stability", "1/(s+1)",
                     "s^1000000", "1e400", "٣", "none", "double_pole", "x", "plus"]),
)
_yamlish = st.recursive(
    _scalars,
    lambda children: st.one_of(st.lists(children, max_size=5),
                               st.dictionaries(st.one_of(st.text(max_size=10),
                                                         st.sampled_from(["free", "nominal", "range", "points",
                                                                          "type", "weight", "gain", "wn"])),
                                               children, max_size=5)),
    max_leaves=20,
)


def _paths(node, prefix=()):
    """Every key path of a nested dict/list (the places a fuzzed value may go)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


_PATHS = [p for p in _paths(GOOD) if p]


def _put(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(_PATHS), _yamlish), min_size=1, max_size=3))
def test_fuzzed_spec_values_give_a_problem_or_spec_error(changes):
    data = copy.deepcopy(GOOD)
    for path, value in changes:
        try:
            _put(data, path, value)
        except (KeyError, IndexError, TypeError):
            pass                        # an earlier change replaced a parent: skip
    try:
        parse(data)
    except SpecError as exc:
        assert exc.problems and all(isinstance(p, str) and len(p) < 2000 for p in exc.problems)


@FUZZ
@given(st.dictionaries(st.text(max_size=12), _yamlish, max_size=6))
def test_fuzzed_top_level_keys(extra):
    data = copy.deepcopy(GOOD)
    data.update(extra)
    try:
        parse(data)
    except SpecError:
        pass


_GOOD_BYTES = yaml.safe_dump(GOOD).encode()


@FUZZ
@given(st.one_of(st.binary(max_size=400),
                 st.tuples(st.integers(0, len(_GOOD_BYTES)), st.binary(max_size=20))
                   .map(lambda t: _GOOD_BYTES[:t[0]] + t[1] + _GOOD_BYTES[t[0]:])))
def test_random_bytes_in_a_file(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "spec.yaml"
    path.write_bytes(data)
    try:
        load(path)
    except SpecError:
        pass
