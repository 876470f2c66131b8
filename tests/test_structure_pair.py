"""The ratio-coordinate enclosure of a real zero-pole pair holds every sampled point (qft.certify.structure_pair)."""

import numpy as np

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
