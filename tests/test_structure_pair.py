"""The ratio-coordinate enclosure of a real zero-pole pair holds every sampled point (qft.certify.structure_pair)."""

import numpy as np
from conftest import LEAD, qftbx_designs

from qft.certify.structure_pair import pair_polar


def test_pair_enclosure_contains_samples():
    rng = np.random.default_rng(1)
    omega = np.logspace(-3, 4, 60)
    for trial in range(400):
        lp = rng.uniform(-2, 3)
        wp = rng.uniform(0, 2) * rng.random() ** 2
        # ratios near 1 (nearly cancelling) half the time, anywhere otherwise
        if trial % 2:
            lr = rng.uniform(-1e-3, 1e-3) * 10 ** rng.uniform(-6, 0)
            wr = rng.uniform(0, 1e-3) * 10 ** rng.uniform(-6, 0)
        else:
            lr, wr = rng.uniform(-3, 3), rng.uniform(0, 2)
        p_lo, p_hi, r_lo, r_hi = 10 ** lp, 10 ** (lp + wp), 10 ** lr, 10 ** (lr + wr)
        m_lo, m_hi, f_lo, f_hi = pair_polar(p_lo, p_hi, r_lo, r_hi, omega)
        p = 10 ** rng.uniform(lp, lp + wp, 50)
        r = 10 ** rng.uniform(lr, lr + wr, 50)
        p = np.r_[p, p_lo, p_hi, p_lo, p_hi]
        r = np.r_[r, r_lo, r_hi, r_hi, r_lo]
        z = r * p
        h = (1 + 1j * omega[None, :] / z[:, None]) / (1 + 1j * omega[None, :] / p[:, None])
        m, f = np.log(np.abs(h)), np.angle(h)
        assert np.all(m >= m_lo[None, :]) and np.all(m <= m_hi[None, :]), trial
        assert np.all(f >= f_lo[None, :]) and np.all(f <= f_hi[None, :]), trial


def test_pair_enclosure_tight_near_cancellation():
    omega = np.logspace(-2, 3, 30)
    m_lo, m_hi, f_lo, f_hi = pair_polar(0.1, 100.0, 1 - 1e-4, 1 + 1e-4, omega)
    assert np.max(m_hi - m_lo) < 3e-4 and np.max(f_hi - f_lo) < 3e-4


def test_shape_enclosure_with_a_ratio_pair_holds_sampled_controllers():
    """The whole shape's polar enclosure over a (p, r) box holds the response of sampled points of the box."""
    from qft.certify.structure import _Enclosure, _ratio_pair

    (_, problem, design, _, _), = qftbx_designs({"dcm-k"})
    st = design.controller_structure
    omega = np.logspace(-2, 3, 40)
    enc = _Enclosure(st, design.realization, omega)
    rng = np.random.default_rng(3)
    for iz, ip in ((0, 1), (0, 2)):
        _, _, ez, ep = _ratio_pair(st, (iz, ip))
        for trial in range(60):
            c = rng.uniform(-1.5, 2.5, 3)
            w = rng.uniform(0, 1, 3) * rng.random()
            if trial % 2:
                c[iz], w[iz] = rng.uniform(-1e-3, 1e-3), rng.uniform(0, 1e-3) * rng.random()   # near-cancelling
            ylo, yhi = c, c + w
            xlo, xhi = ylo.copy(), yhi.copy()
            xlo[iz], xhi[iz] = ylo[iz] + ylo[ip], yhi[iz] + yhi[ip]
            m_lo, m_hi, f_lo, f_hi = enc.polar(xlo, xhi, (ez, ep, (10 ** ylo[ip], 10 ** yhi[ip]),
                                                         (10 ** ylo[iz], 10 ** yhi[iz])))
            for _ in range(8):
                y = ylo + rng.random(3) * (yhi - ylo)
                x = y.copy()
                x[iz] = y[iz] + y[ip]
                h = st.expression(tuple(10 ** x), 1.0).freqresp(omega)
                m, f = np.log(np.abs(h)), np.angle(h)
                assert np.all(m >= m_lo - 1e-9) and np.all(m <= m_hi + 1e-9), trial
                inside = ((f - f_lo) % (2 * np.pi)) <= (f_hi - f_lo) + 1e-9
                assert np.all(inside | (f_hi - f_lo >= 2 * np.pi)), trial


def test_qftbx_designs_are_never_discarded_in_ratio_coordinates():
    from qft.certify.structure import box_excluded

    for name, problem, design, values, gain in qftbx_designs({"acc90", "dcm-T33", "msf-extended", "dcm-k",
                                                            "maglev-upper", "fopdt"}):
        for rel in (0.0, 1e-6):
            assert not box_excluded(problem, design, values, gain, "design-frequencies", rel=rel, pair="auto"), name
        if name in ("acc90", "dcm-T33", "msf-extended"):           # these pass the dense check too
            assert not box_excluded(problem, design, values, gain, "dense", pair="auto"), name


def test_ratio_coordinates_give_a_lower_bound_below_every_design():
    """A lead plus a free pole: with and without ratio coordinates, each certified bound is below each design."""
    from qft.certify.structure import certify_structure
    from qft.spec import parse


    problem, design = parse(dict(LEAD, controller=LEAD["controller"] + [{"real_pole": {"free": [1, 1000]}}]))
    plain = certify_structure(problem, design, time_budget_s=3.0, posing="design-frequencies")
    ratio = certify_structure(problem, design, time_budget_s=3.0, posing="design-frequencies", pair="auto")
    assert plain.status == ratio.status == "optimal"
    for c in (plain, ratio):
        for d in (plain, ratio):
            if d.upper_bound is not None:
                assert c.lower_bound <= d.upper_bound * (1 + 1e-9)
    assert ratio.open_box is None or all(lo <= hi for lo, hi in ratio.open_box)


def test_whole_axis_rows_are_opt_in_beyond_the_grid_for_weight_specs_only():
    from qft.certify.structure_rows import proof_rows
    from qft.check import _spec_grid

    (_, problem, design, values, gain), = qftbx_designs({"msf-extended"})
    plain = proof_rows(problem, "dense")
    wide = proof_rows(problem, "dense", whole_axis_decades=2.0)
    assert plain.omega_all.size < wide.omega_all.size
    for (spec, om, *_), (_, om_w, *_) in zip(plain.groups, wide.groups):
        grid = np.asarray(_spec_grid(problem, spec, 1000, 1.0))
        assert om.min() >= grid.min() and om.max() <= grid.max()
        if spec.type == "tracking":
            assert np.array_equal(om, om_w)
        else:
            assert om_w.max() > 10 * grid.max() and om_w.min() < grid.min() / 10
    # QFTbx's design passes the full check (whole axis included): never discarded with these rows either
    from qft.certify.structure import box_excluded

    assert not box_excluded(problem, design, values, gain, "dense", whole_axis_decades=2.0)
