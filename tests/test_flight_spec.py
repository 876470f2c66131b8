"""Flight spec validation (qft.flight.spec), the Vehicle, and run_simulation against fly."""

import copy
import os
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import SPECS

import qft
from qft.errors import SpecError
from qft.flight import fly, load_flight_spec, run_simulation, step_envelope
from qft.flight.model import family
from qft.flight.run import _exported_filters
from qft.flight.spec import MAX_SPEC_BYTES
from qft.vehicle import Vehicle

FLIGHT = os.path.join(SPECS, "quadrotor.yaml")


def _base():
    with open(FLIGHT) as fh:
        data = yaml.safe_load(fh)
    data["design"] = os.path.join(SPECS, data["design"])
    return data


def _write(tmp_path, data, name="flight.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _problems(path):
    with pytest.raises(SpecError) as info:
        load_flight_spec(path)
    return info.value.problems


def _set(path):
    """A mutation setting the dotted key ``path`` (``a.b[1]``) to a value."""
    def mutate(data, value):
        keys = path.replace("]", "").replace("[", ".").split(".")
        d = data
        for k in keys[:-1]:
            d = d[int(k)] if isinstance(d, list) else d.setdefault(k, {})
        last = keys[-1]
        if isinstance(d, list):
            d[int(last)] = value
        else:
            d[last] = value
    return mutate


def _delete(path):
    def mutate(data, _):
        keys = path.split(".")
        d = data
        for k in keys[:-1]:
            d = d[k]
        del d[keys[-1]]
    return mutate


# (key path that must be named, mutation, value, words the message must hold)
CASES = [
    # top level
    ("colour", _set("colour"), 1, "unknown key"),
    ("qft_flight", _set("qft_flight"), True, "version 1"),
    ("qft_flight", _set("qft_flight"), 2, "version 1"),
    ("qft_flight", _delete("qft_flight"), None, "missing"),
    ("name", _set("name"), ["a"], "string"),
    ("design", _set("design"), 3, "string"),
    ("design", _set("design"), ["pitch.yaml"], "string"),
    ("design", _set("design"), "missing.yaml", "no such spec file"),
    ("design", _set("design"), SPECS, "not a regular file"),
    ("fuzzy", _delete("fuzzy"), None, "missing"),
    # export
    ("export.rate_hz", _set("export.rate_hz"), 0, "(0, 100000]"),
    ("export.rate_hz", _set("export.rate_hz"), 200000, "(0, 100000]"),
    ("export.rate_hz", _set("export.rate_hz"), float("nan"), "finite"),
    ("export.method", _set("export.method"), "euler", "tustin, zoh, matched"),
    ("export.prewarp", _set("export.prewarp"), 1, "unknown key"),
    # vehicle
    ("vehicle.kT", _set("vehicle.kT"), -1, "> 0"),
    ("vehicle.mass_kg", _set("vehicle.mass_kg"), "heavy", "finite number"),
    ("vehicle.km", _set("vehicle.km"), float("inf"), "finite number"),
    ("vehicle.Ixx", _delete("vehicle.Ixx"), None, "missing"),
    ("vehicle.frame", _set("vehicle.frame"), "h", "x, plus"),
    ("vehicle.colour", _set("vehicle.colour"), 1, "unknown key"),
    ("vehicle", _set("vehicle"), [1, 2], "mapping"),
    # family
    ("family.inertia_points", _set("family.inertia_points"), 0, "whole number in [1, 50]"),
    ("family.inertia_points", _set("family.inertia_points"), 51, "whole number in [1, 50]"),
    ("family.km_points", _set("family.km_points"), 2.5, "whole number"),
    ("family.km_points", _set("family.km_points"), True, "whole number"),
    ("family.spread", _set("family.spread"), 0.9, "[0, 0.9)"),
    ("family.spread", _set("family.spread"), -0.1, "[0, 0.9)"),
    ("family.size", _set("family.size"), 3, "unknown key"),
    # fuzzy
    ("fuzzy.x.error_step_m", _set("fuzzy.x.error_step_m"), 0, "> 0"),
    ("fuzzy.y.gain", _set("fuzzy.y.gain"), 1, "unknown key"),
    ("fuzzy.z.output_step_n", _delete("fuzzy.z.output_step_n"), None, "missing"),
    ("fuzzy.w", _set("fuzzy.w"), {}, "unknown key"),
    # baseline
    ("baseline.attitude.ATC_RAT_PIT_P", _set("baseline.attitude.ATC_RAT_PIT_P"), "x", "finite number"),
    ("baseline.attitude.ATC_RAT_PIT_I", _set("baseline.attitude.ATC_RAT_PIT_I"), -1, ">= 0"),
    ("baseline.attitude.ATC_YAW_P", _set("baseline.attitude.ATC_YAW_P"), 1, "unknown key"),
    ("baseline.position.vel_p", _set("baseline.position.vel_p"), 0, "> 0"),
    ("baseline.position.max_tilt_deg", _set("baseline.position.max_tilt_deg"), 95, "(0, 90)"),
    ("baseline.position.acc_p", _set("baseline.position.acc_p"), 1, "unknown key"),
    ("baseline.speed", _set("baseline.speed"), 1, "unknown key"),
    # scenarios
    ("scenarios.loop", _set("scenarios.loop"), {}, "unknown key"),
    ("scenarios.step.amplitudes_deg[1]", _set("scenarios.step.amplitudes_deg[1]"), "a", "finite number, got 'a'"),
    ("scenarios.step.amplitudes_deg[0]", _set("scenarios.step.amplitudes_deg[0]"), 81, "[-80, 80]"),
    ("scenarios.step.amplitudes_deg[2]", _set("scenarios.step.amplitudes_deg[2]"), 0, "not be 0"),
    ("scenarios.step.amplitudes_deg", _set("scenarios.step.amplitudes_deg"), [], "non-empty list"),
    ("scenarios.step.amplitudes_deg", _set("scenarios.step.amplitudes_deg"), 5, "non-empty list"),
    ("scenarios.step.duration_s", _set("scenarios.step.duration_s"), 601, "(0, 600]"),
    ("scenarios.step.duration_s", _set("scenarios.step.duration_s"), 0, "(0, 600]"),
    ("scenarios.step.t_step_s", _set("scenarios.step.t_step_s"), 4.0, "before the end"),
    ("scenarios.step.dt", _set("scenarios.step.dt"), 1, "unknown key"),
    ("scenarios.disturbance.duration_s", _set("scenarios.disturbance.duration_s"), "6 s", "finite number"),
    ("scenarios.disturbance.release_s", _set("scenarios.disturbance.release_s"), -1, "[0, 600]"),
    ("scenarios.disturbance.mass_kg", _set("scenarios.disturbance.mass_kg"), 1, "unknown key"),
    ("scenarios.square.side_m", _set("scenarios.square.side_m"), 0, "> 0"),
    ("scenarios.square.duration_s", _set("scenarios.square.duration_s"), 1e9, "600"),
    ("scenarios.square.corners", _set("scenarios.square.corners"), 4, "unknown key"),
    ("scenarios.wind.constant_n", _set("scenarios.wind.constant_n"), [1, 2], "list of 3"),
    ("scenarios.wind.gust_n[1]", _set("scenarios.wind.gust_n"), [0, "b", 0], "finite number"),
    ("scenarios.wind.gust_duration_s", _set("scenarios.wind.gust_duration_s"), 0, "(0, 600]"),
    ("scenarios.wind.applies_to[0]", _set("scenarios.wind.applies_to"), ["hover"], "step, disturbance, square"),
    ("scenarios.wind.speed", _set("scenarios.wind.speed"), 1, "unknown key"),
]


@pytest.mark.parametrize("key, mutate, value, words", CASES, ids=[f"{c[0]}={c[2]!r}"[:60] for c in CASES])
def test_each_problem_names_its_key(tmp_path, key, mutate, value, words):
    data = _base()
    mutate(data, value)
    problems = _problems(_write(tmp_path, data))
    hits = [p for p in problems if p.startswith(f"{key}:")]
    assert hits, problems
    assert any(words in p for p in hits), hits


def test_the_example_spec_is_valid_and_its_vehicle_is_a_vehicle():
    flight = load_flight_spec(FLIGHT)
    v = flight["vehicle"]
    assert isinstance(v, Vehicle) and v.frame == "plus" and v.mass_kg == 1.26
    # hand-computed: kT * Omega_max^2 = 1.5e-6 * 2030^2 N; plus frame: full-scale torque T_max l
    assert v.max_thrust_n == pytest.approx(6.18135, rel=1e-12)
    assert v.torque_full_scale_nm == pytest.approx(6.18135 * 0.26, rel=1e-12)
    assert os.path.samefile(flight["_design_path"], os.path.join(SPECS, "pitch_handshaped.yaml"))


def test_vehicle_keeps_the_realize_semantics():
    x = Vehicle("pitch", "x", 0.25, 1e-6, 1e-8, 8.0)
    assert x.torque_full_scale_nm == pytest.approx(2 ** 0.5 * 8.0 * 0.25)
    assert x.imax == 0.5 and x.mass_kg is None and not x.has_flight_fields
    assert x.to_dict() == {"axis": "pitch", "frame": "x", "arm_length_m": 0.25, "kT": 1e-6, "kQ": 1e-8,
                           "max_thrust_n": 8.0, "imax": 0.5, "torque_full_scale_nm": x.torque_full_scale_nm}
    with pytest.raises(ValueError, match="frame"):
        Vehicle.for_flight(1, 0.2, 1e-6, 1e-8, 1e-2, 1e-2, 2e-2, 0.1, 2000, frame="h")
    with pytest.raises(ValueError, match="flight model needs"):
        family(x)


def test_the_flight_model_is_built_from_the_vehicle():
    v = Vehicle.for_flight(1.0, 0.2, 2e-6, 3e-8, 0.01, 0.02, 0.03, 0.05, 1000.0)
    arrays, cases = family(v, 2, 3, 0.5)
    assert arrays.n == 6 and len(cases) == 6
    np.testing.assert_allclose(arrays.I[0], [0.005, 0.01, 0.015])       # inertia scale 0.5
    np.testing.assert_allclose(arrays.km[:3], [0.025, 0.05, 0.075])
    assert arrays.omega_max == 1000.0 and not arrays.m.flags.writeable
    # a mapping with the spec's keys gives the same arrays
    same, _ = family({"mass_kg": 1.0, "arm_length_m": 0.2, "kT": 2e-6, "kQ": 3e-8, "Ixx": 0.01, "Iyy": 0.02,
                      "Izz": 0.03, "km": 0.05, "max_motor_speed_rad_s": 1000.0}, 2, 3, 0.5)
    np.testing.assert_array_equal(same.I, arrays.I)


def test_every_problem_is_reported_at_once(tmp_path):
    data = _base()
    data["vehicle"]["kT"] = -1
    data["colour"] = 1
    data["family"]["spread"] = 2
    data["scenarios"]["step"]["amplitudes_deg"] = [5, "a"]
    data["export"]["method"] = "euler"
    problems = _problems(_write(tmp_path, data))
    for key in ("vehicle.kT", "colour", "family.spread", "scenarios.step.amplitudes_deg[1]", "export.method"):
        assert any(p.startswith(key + ":") for p in problems), (key, problems)
    assert len(problems) == 5, problems


def test_design_is_relative_to_the_flight_spec_folder(tmp_path):
    data = _base()
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "d.yaml").write_text(Path(data["design"]).read_text())
    data["design"] = "d.yaml"
    flight = load_flight_spec(_write(sub, data))
    assert os.path.samefile(flight["_design_path"], sub / "d.yaml")
    assert any(p.startswith("design:") for p in _problems(_write(tmp_path, data)))   # not next to this one


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    out = {}

    def load():
        try:
            load_flight_spec(str(fifo))
        except SpecError as exc:
            out["error"] = str(exc)
    t = threading.Thread(target=load, daemon=True)
    t.start()
    t.join(5.0)
    if t.is_alive():                      # unblock the reader so the test process can end
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        pytest.fail("load_flight_spec blocked on a FIFO")
    assert "FIFO" in out["error"]


@pytest.mark.parametrize("path, words", [("/dev/zero", "device"), (os.path.dirname(FLIGHT), "directory")])
def test_devices_and_directories_are_refused(path, words):
    problems = _problems(path)
    assert len(problems) == 1 and words in problems[0] and "regular file" in problems[0]


def test_a_file_over_one_mib_is_refused(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("# " + "x" * (2 * MAX_SPEC_BYTES) + "\n")
    problems = _problems(str(path))
    assert "bytes" in problems[0] and str(MAX_SPEC_BYTES) in problems[0]


def test_duplicate_keys_are_refused(tmp_path):
    text = Path(FLIGHT).read_text().replace("  kQ: 2.5e-8\n", "  kQ: 2.5e-8\n  kT: 2.0e-6\n", 1)
    text = text.replace("design: pitch_handshaped.yaml", f"design: {os.path.join(SPECS, 'pitch_handshaped.yaml')}")
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    problems = _problems(str(path))
    assert len(problems) == 1 and "duplicate key 'kT'" in problems[0] and "line" in problems[0]


def test_an_alias_bomb_is_refused(tmp_path):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 10) + "]" for k in range(1, 12)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    problems = _problems(str(path))
    assert len(problems) == 1 and "alias" in problems[0] and len(problems[0]) < 500


@pytest.mark.parametrize("text", ["[" * 1000 + "]" * 1000, "\n".join("  " * k + f"k{k}:" for k in range(1000)) + " 1"],
                         ids=["flow", "block"])
def test_deep_nesting_is_refused(tmp_path, text):
    path = tmp_path / "deep.yaml"
    path.write_text(text + "\n")
    problems = _problems(str(path))
    assert len(problems) == 1 and "nested deeper than 50" in problems[0]


@pytest.mark.parametrize("encoding, words", [("utf-16", "UTF-16"), ("utf-16-le", "UTF-16"), ("latin-1", "UTF-8")])
def test_non_utf8_files_are_refused_clearly(tmp_path, encoding, words):
    path = tmp_path / "enc.yaml"
    path.write_bytes(Path(FLIGHT).read_text(encoding="utf-8").replace("qft_flight: 1", "qft_flight: 1 # é")
                     .encode(encoding))
    problems = _problems(str(path))
    assert len(problems) == 1 and words in problems[0]


def test_long_values_are_truncated_in_messages(tmp_path):
    data = _base()
    data["vehicle"]["kT"] = "k" * 10000
    data["scenarios"]["step"]["amplitudes_deg"] = list(range(5000)) + ["a"]
    problems = _problems(_write(tmp_path, data))
    assert any(p.startswith("vehicle.kT:") for p in problems)
    assert max(len(p) for p in problems) < 200


def test_top_level_must_be_a_mapping(tmp_path):
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    assert "mapping" in _problems(str(path))[0]


def test_fly_rejects_unknown_choices():
    flight = load_flight_spec(FLIGHT)
    for kwargs in ({"scenario": "loop"}, {"scenario": "step", "attitude": "pid"},
                   {"scenario": "step", "position": "lqr"}):
        with pytest.raises(SpecError):
            fly(flight, export_data={}, **kwargs)


@pytest.mark.slow
def test_run_simulation_step_matches_fly_and_step_envelope(tmp_path):
    data = _base()
    data["family"] = {"inertia_points": 2, "km_points": 1, "spread": 0.25}
    data["scenarios"]["step"] = {"amplitudes_deg": [5, 25], "t_step_s": 0.2, "duration_s": 1.5}
    path = _write(tmp_path, data)
    fractions = []
    result = run_simulation(path, "step", progress=fractions.append)
    # independent path: what the CLI did before run_simulation existed
    flight = load_flight_spec(path)
    design = qft.load_spec(flight["_design_path"])
    _, export = _exported_filters(flight["_design_path"], 400.0, "tustin")
    _, m = fly(copy.deepcopy(flight), "step", export)
    *_, exc = step_envelope(m, design)
    assert result.metrics["summary"]["worst_excursion"] == exc.max()
    assert result.passed == bool((exc <= 1e-12).all())
    assert result.lines[0] == "step: 4 cases, attitude qft, position fuzzy"
    assert f"{exc.max():.4g} (of the step)" in result.lines[1]
    assert result.lines[1].endswith("PASS" if result.passed else "FAIL")
    header, rows = result.tables["metrics.csv"]
    assert header == ("case", "inside", "worst_excursion") and len(rows) == 4
    assert fractions[-1] == 1.0 and fractions == sorted(fractions)
    figs = __import__("qft.flight", fromlist=["render_simulation"]).render_simulation(result)
    assert list(figs) == ["step_envelope"]


@pytest.mark.slow
def test_run_simulation_square_flies_the_asked_configuration_first(tmp_path):
    # --attitude / --position are honoured: the asked configuration is flown and reported first, then the
    # comparison configurations
    data = _base()
    data["family"] = {"inertia_points": 1, "km_points": 1, "spread": 0.0}
    data["scenarios"]["square"]["duration_s"] = 2.0
    result = run_simulation(_write(tmp_path, data), "square", attitude="ardupilot", position="ardupilot")
    assert result.passed is None
    assert list(result.histories) == [("ardupilot", "ardupilot"), ("qft", "fuzzy"), ("qft", "ardupilot")]
    header, rows = result.tables["comparison.csv"]
    assert len(rows) == 15 and rows[0][:2] == ("ardupilot attitude + ardupilot position", "x_m")
    assert result.texts["comparison.md"].splitlines()[2].startswith("| ardupilot attitude + ardupilot position | x_m")
    assert "attitude ardupilot, position ardupilot" in result.lines[0]
    result = run_simulation(_write(tmp_path, data), "square")
    assert list(result.histories) == [("qft", "fuzzy"), ("ardupilot", "ardupilot"), ("qft", "ardupilot")]
    assert len(result.lines) == 16 and "attitude qft, position fuzzy" in result.lines[0]
