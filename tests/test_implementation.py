"""Sampled-data design in the w-plane (``implementation:``), against independent oracles.

Oracles: python-control's own zero-order-hold discretization (``sample_system``) evaluated on the
unit circle; for a fractional dead time, the ZOH pulse response built from the continuous step
response (``h[k] = y(kT - tau) - y((k-1)T - tau)``, scipy's ``step``); closed-loop stability of the
discrete loop ``Tustin(C) Pd`` from python-control's ``feedback`` poles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import qft
from qft.errors import SpecError
from qft.implementation import Implementation, SensorFilter, discrete_plant, real_omega, to_w, w_omega

control = pytest.importorskip("control")

PITCH = "1/(Iyy*s^2*(km*s + 1))"


def _zpk_response(g, zeros, poles, z):
    z = np.asarray(z, dtype=complex)
    return g * np.prod(z[:, None] - zeros[None, :], axis=1) / np.prod(z[:, None] - poles[None, :], axis=1)


@pytest.mark.parametrize("filters,delay", [((), 0), ((), 1), ((SensorFilter(2, 80.0),), 1),
                                           ((SensorFilter(1, 40.0), SensorFilter(2, 150.0)), 2)])
def test_discrete_plant_equals_python_control_zoh(filters, delay):
    impl = Implementation(400.0, delay_samples=delay, sensor_filters=filters)
    num, den = np.array([1.0]), np.convolve([0.0123, 0.0, 0.0], [0.1, 1.0])
    G = control.tf(num, den)
    for f in filters:
        G = G * control.tf(*f.tf())
    # state space (not a z-polynomial, whose rounding moves the double pole at z = 1)
    Gd = control.sample_system(control.ss(G), impl.dt, method="zoh")
    omega = np.geomspace(0.01, 0.999 * impl.nyquist_rad_s, 300)
    z = np.exp(1j * omega * impl.dt)
    ref = np.array([complex(Gd(zz)) for zz in z]) / z ** delay
    got = _zpk_response(*discrete_plant(num, den, 0.0, impl), z)
    assert np.max(np.abs(got / ref - 1)) < 1e-7


@pytest.mark.parametrize("tau_samples", [0.3, 1.0, 2.75])
def test_fractional_dead_time_pulse_response(tau_samples):
    """Modified z-transform vs the ZOH pulse response built from the closed-form continuous step response."""
    from scipy import signal

    impl = Implementation(100.0, delay_samples=0)
    T = impl.dt
    tau = tau_samples * T
    num, den = np.array([2.0, 3.0]), np.array([1.0, 1.5, 4.0])          # proper, with a zero
    g, zeros, poles = discrete_plant(num, den, tau, impl)
    n = 60
    nz = np.real(g * np.poly(zeros)) if zeros.size else np.array([g])
    dz = np.real(np.poly(poles))
    b = np.r_[np.zeros(dz.size - nz.size), nz]             # the same powers of z^-1 as dz
    h = signal.lfilter(b, dz, np.r_[1.0, np.zeros(n - 1)])

    # the continuous step response in closed form, y(t) = C A^-1 (e^{At} - I) B + D (A is invertible here)
    from scipy.linalg import expm

    sys = signal.StateSpace(*signal.tf2ss(num, den))
    A, B, C, D = sys.A, sys.B, sys.C, sys.D

    def y_step(t):
        out = []
        for tt in np.atleast_1d(t):
            if tt <= 0:
                out.append(0.0)
            else:
                out.append(float((C @ np.linalg.solve(A, (expm(A * tt) - np.eye(A.shape[0])) @ B) + D)[0, 0]))
        return np.array(out)

    k = np.arange(n)
    ref = y_step(k * T - tau) - y_step((k - 1) * T - tau)
    assert np.max(np.abs(h - ref)) < 1e-9 * np.max(np.abs(ref))


def test_w_plane_response_is_the_unit_circle_response():
    impl = Implementation(250.0, delay_samples=1, prewarp_rad_s=30.0, sensor_filters=(SensorFilter(2, 60.0),))
    g, zeros, poles = discrete_plant([1.0], [0.02, 0.3, 0.0, 0.0], 0.0, impl)
    nw, dw = to_w(g, zeros, poles, impl.k)
    omega = np.geomspace(0.05, 0.99 * impl.nyquist_rad_s, 200)
    nu = w_omega(omega, impl)
    got = np.polyval(nw, 1j * nu) / np.polyval(dw, 1j * nu)
    ref = _zpk_response(g, zeros, poles, np.exp(1j * omega * impl.dt))
    assert np.max(np.abs(got / ref - 1)) < 1e-8
    assert np.allclose(real_omega(nu, impl), omega, rtol=1e-12)
    # prewarped: nu equals omega at the prewarp frequency
    assert math.isclose(float(w_omega(30.0, impl)), 30.0, rel_tol=1e-12)


def _spec(tmp_path, implementation: str, controller: str, extra: str = "") -> str:
    text = f"""qft: 1
name: pitch sampled
plant:
  expression: "{PITCH}"
  parameters:
    Iyy: {{nominal: 12.3e-3, range: ["-25%", "+25%"], points: 3}}
    km:  {{nominal: 0.1, range: ["-25%", "+25%"], points: 3}}
frequencies: [1, 5, 10, 20, 50]
implementation:
{implementation}
specs:
  - {{type: stability, weight: 1.2}}
controller: "{controller}"
{extra}"""
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return str(p)


def _discrete_loop_stable(problem, controller_text, impl):
    """Oracle: Tustin(C) (python-control) times each plant's ZOH equivalent (python-control), closed."""
    C = qft.interop.to_control(qft.expr.Expression.parse(controller_text))
    Cd = control.sample_system(C, impl.dt, method="tustin",
                               prewarp_frequency=impl.prewarp_rad_s) if impl.prewarp_rad_s else \
        control.sample_system(C, impl.dt, method="tustin")
    delay = control.tf([1.0], [1.0] + [0.0] * impl.delay_samples, impl.dt)
    cont = problem.continuous.plant
    out = []
    for i in range(cont.n_plants):
        r = cont.rational(i)
        Pd = control.sample_system(control.tf(r.num, r.den), impl.dt, method="zoh")
        cl = control.feedback(Cd * delay * Pd, 1)
        out.append(bool(np.all(np.abs(control.poles(cl)) < 1 - 1e-9)))
    return out


@pytest.mark.parametrize("rate", [400, 100, 60])
def test_w_plane_stability_equals_the_discrete_loop(tmp_path, rate):
    """Plant by plant, the w-plane stability verdict is the discrete loop's (mixed verdicts included)."""
    controller = "(0.052*s^2 + 1.3*s + 5.2 + 2.6/s)/((s/200 + 1)^2)"
    problem, design = qft.load(_spec(tmp_path, f"  rate_hz: {rate}\n  delay_samples: 1", controller))
    ours = [r.stable for r in design.loop().stability(problem.plant).plants]
    oracle = _discrete_loop_stable(problem, controller, problem.implementation)
    assert ours == oracle
    assert {400: 9, 100: 6, 60: 1}[rate] == sum(oracle)      # all, some, one: the comparison can fail


def test_w_plane_margin_equals_the_discrete_loop_margin(tmp_path):
    """The checker's worst |T| on the w-plane problem is the max of Tustin(C) Pd on the unit circle (python-control)."""
    controller = "(0.02*s^2 + 0.3*s + 0.5)/((s/50 + 1)^2)"
    path = _spec(tmp_path, "  rate_hz: 400\n  delay_samples: 1\n  sensor_filters: [{lowpass2p_hz: 80}]", controller)
    problem, design = qft.load(path)
    impl = problem.implementation
    from qft.check import check_design

    rep = check_design(problem, design, whole_axis=True)
    C = qft.interop.to_control(qft.expr.Expression.parse(controller))
    Cd = control.sample_system(C, impl.dt, method="tustin")
    omega = np.geomspace(0.01, 0.9999 * impl.nyquist_rad_s, 20000)
    z = np.exp(1j * omega * impl.dt)
    worst = 0.0
    cont = problem.continuous.plant
    for i in range(cont.n_plants):
        r = cont.rational(i)
        G = control.tf(r.num, r.den) * control.tf(*SensorFilter(2, 80.0).tf())
        L = np.array([complex(Cd(zz)) for zz in z]) * \
            control.sample_system(G, impl.dt, method="zoh")(z) / z
        worst = max(worst, float(np.max(np.abs(L / (1 + L)))))
    spec = rep.specs[0]
    wa = spec.whole_axis
    assert wa is not None and wa.certified
    margin_oracle = 20 * math.log10(1.2 / worst)
    # the certificate's worst is the true maximum: never above the grid's, and close to it
    assert margin_oracle - 0.01 <= wa.margin_db <= margin_oracle + 1e-6, (wa.margin_db, margin_oracle)
    assert abs(spec.worst.margin_db - margin_oracle) < 0.01


def test_refusals_name_the_key(tmp_path):
    cases = [("  rate_hz: -4", "implementation.rate_hz"),
             ("  rate_hz: 400\n  method: zoh", "implementation.method"),
             ("  rate_hz: 400\n  delay_samples: 1.5", "implementation.delay_samples"),
             ("  rate_hz: 400\n  sensor_filters: [{notch_hz: 3}]", "implementation.sensor_filters[0]"),
             ("  rate_hz: 400\n  bogus: 1", "implementation"),
             ("  rate_hz: 5", "frequencies")]                  # 50 rad/s above the 15.7 rad/s Nyquist
    for body, key in cases:
        with pytest.raises(SpecError) as exc:
            qft.load(_spec(tmp_path, body, "1"))
        assert key in str(exc.value), (body, str(exc.value))


def _sampled_pitch_subset(tmp_path):
    """specs/pitch_sampled.yaml's design on a 3 x 3 grid of the same box (a fast stand-in for the 37 plants)."""
    import yaml

    with open("specs/pitch_sampled.yaml") as f:
        data = yaml.safe_load(f)
    for p in data["plant"]["parameters"].values():
        p["points"] = 3
    path = tmp_path / "sampled.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def test_export_of_a_sampled_design_passes_by_construction(tmp_path):
    from click.testing import CliRunner

    from qft_cli.main import cli

    spec = _sampled_pitch_subset(tmp_path)
    res = CliRunner().invoke(cli, ["export", spec, "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert "sampled-data loop at 400 Hz (exact: 400 Hz, zero-order hold, 1-sample computation delay" in res.output
    assert "controller error up to 400 rad/s: gain 0.000 %, phase 0.000 deg" in res.output
    data = yaml_load(tmp_path / "o" / "sampled.qftexport.yaml")
    assert data["implementation"]["rate_hz"] == 400
    assert data["verification"]["checks"]["sampled_data"]["passed"] is True
    # the discrete filter is the w-plane design on the unit circle (the exported loop is the checked one)
    assert data["verification"]["frequency_response"]["controller"]["max_gain_error_pct"] < 1e-6
    # refusals: another rate, a firmware target
    for args, key in ((["--rate", "500"], "--rate"), (["--target", "ardupilot"], "--target")):
        res = CliRunner().invoke(cli, ["export", spec, "--out", str(tmp_path / "r"), *args])
        assert res.exit_code == 2 and key in res.output, res.output
        assert not (tmp_path / "r").exists()


def yaml_load(path):
    import yaml

    with open(path) as f:
        return yaml.safe_load(f)


def test_sampled_step_response_equals_a_hybrid_simulation(tmp_path):
    """The discrete loop's step response at the sample instants vs a hand-written hybrid simulation.

    The oracle: the plant integrated exactly over each sample interval (matrix exponential) with the
    held command, the controller's Tustin difference equation written out by hand, one sample of
    computation delay; nothing of qft's discretization is used.
    """
    from scipy.linalg import expm
    from scipy.signal import tf2ss

    from qft.timedomain import _simulate_sampled

    J, tau, k, a, b, rate = 0.0123, 0.1, 0.6, 2.0, 40.0, 100.0
    text = f"""qft: 1
name: hybrid oracle
plant:
  expression: "1/({J}*s^2*({tau}*s + 1))"
frequencies: [1, 5]
implementation: {{rate_hz: {rate}, delay_samples: 1}}
specs:
  - {{type: stability, weight: 1.2}}
  - {{type: tracking, lower: "1/(s + 1)^2", upper: "1/(s/20 + 1)"}}
controller: "{k}*(s/{a} + 1)/(s/{b} + 1)"
prefilter: "1"
"""
    path = tmp_path / "h.yaml"
    path.write_text(text)
    problem, design = qft.load(str(path))
    T = 1.0 / rate
    n = 300
    t = np.arange(n) * T
    Y, _, _, _ = _simulate_sampled(problem, design, problem.specs[1], t)

    A, B, C, D = tf2ss([1.0], np.convolve([J, 0.0, 0.0], [tau, 1.0]))
    M = np.zeros((A.shape[0] + 1, A.shape[0] + 1))
    M[:-1, :-1], M[:-1, -1:] = A, B
    E = expm(M * T)
    Phi, Gam = E[:-1, :-1], E[:-1, -1:]
    K = 2.0 / T
    # Tustin of k (s/a + 1)/(s/b + 1): (n1 z + n0)/(d1 z + d0)
    n1, n0 = k * (K / a + 1), k * (1 - K / a)
    d1, d0 = K / b + 1, 1 - K / b
    x = np.zeros((A.shape[0], 1))
    e_prev = u_prev = 0.0
    u_applied = 0.0                       # the command computed one sample earlier (the delay)
    y_ref = []
    for _ in range(n):
        y = float((C @ x)[0, 0])
        y_ref.append(y)
        e = 1.0 - y
        u = (n1 * e + n0 * e_prev - d0 * u_prev) / d1
        e_prev, u_prev = e, u
        x = Phi @ x + Gam * u_applied
        u_applied = u
    y_ref = np.array(y_ref)
    assert np.max(np.abs(Y[0] - y_ref)) < 1e-9 * max(1.0, np.max(np.abs(y_ref)))
    assert np.max(np.abs(y_ref)) > 0.5                       # it moved: the comparison can fail


def test_null_values_are_refused_and_yaml_text_numbers_read(tmp_path):
    """A null value must never drop the block (a continuous verdict instead of the sampled one)."""
    for body, key in (("  rate_hz: null", "implementation.rate_hz"),
                      ("  rate_hz: 400\n  delay_samples: null", "implementation.delay_samples"),
                      ("  rate_hz: 400\n  prewarp_rad_s: null", "implementation.prewarp_rad_s")):
        with pytest.raises(SpecError) as exc:
            qft.load(_spec(tmp_path, body, "1"))
        assert key in str(exc.value)
    problem, _ = qft.load(_spec(tmp_path, "  rate_hz: 4e2", "1"))       # YAML 1.1 text '4e2'
    assert problem.implementation is not None and problem.implementation.rate_hz == 400.0


def test_fast_sensor_filters_at_a_high_rate_load(tmp_path):
    """Two 1 kHz 2-pole filters at 8 kHz: the filter polynomial's leading coefficient is ~1e-15 of the rest."""
    body = "  rate_hz: 8000\n  sensor_filters: [{lowpass2p_hz: 1000}, {lowpass2p_hz: 1000}, {lowpass1p_hz: 1.0e+5}]"
    problem, _ = qft.load(_spec(tmp_path, body, "1"))
    impl = problem.implementation
    r = problem.continuous.plant.rational(0)
    G = control.tf(r.num, r.den)
    for f in impl.sensor_filters:
        G = G * control.tf(*f.tf())
    Gd = control.sample_system(control.ss(G), impl.dt, method="zoh")
    omega = np.array([1.0, 100.0, 3000.0])
    z = np.exp(1j * omega * impl.dt)
    ref = np.array([complex(Gd(zz)) for zz in z]) / z
    got = problem.plant.freqresp(w_omega(omega, impl))[0]
    assert np.max(np.abs(got / ref - 1)) < 1e-6


def test_a_long_dead_time_is_refused_naming_the_plant(tmp_path):
    import pathlib

    text = pathlib.Path(_spec(tmp_path, "  rate_hz: 400", "1")).read_text().replace(PITCH, PITCH + "*exp(-0.03*s)")
    path = tmp_path / "d.yaml"
    path.write_text(text)
    with pytest.raises(SpecError) as exc:
        qft.load(str(path))
    assert "plant: a dead time of 0.03 s is 12 samples" in str(exc.value)


def test_the_report_says_the_csv_frequencies_are_w_plane(tmp_path):
    from click.testing import CliRunner

    from qft_cli.main import cli

    spec = _sampled_pitch_subset(tmp_path)
    res = CliRunner().invoke(cli, ["design", spec, "--out", str(tmp_path / "o")])
    assert res.exit_code in (0, 1), res.output
    summary = (tmp_path / "o" / "summary.txt").read_text()
    assert "every omega above (and in templates.csv and bounds.csv) is nu = K tan(omega T/2)" in summary
