import math

import numpy as np

from fptfc_mj.method import performance


def test_exponential_closed_form():
    rho, _ = performance.exponential(np.array([0.0, 1.0, 2.0, 5.0]), theta0=8, theta_T=1, T=2,
                                     base=math.e)
    # t = 1: (8 - 1/2) e^(1 - 2/1) + 1 = 7.5/e + 1.
    np.testing.assert_allclose(rho, [9.0, 7.5 / math.e + 1.0, 1.0, 1.0], rtol=1e-14)


def test_exponential_derivative_against_finite_differences():
    t = np.linspace(0.01, 1.99, 397)
    h = 1e-6
    kw = dict(theta0=8, theta_T=1, T=2, base=math.e)
    _, rho_dot = performance.exponential(t, **kw)
    rho = lambda x: performance.exponential(x, **kw)[0]  # noqa: E731
    fd = (rho(t + h) - rho(t - h)) / (2 * h)
    np.testing.assert_allclose(rho_dot, fd, rtol=1e-6, atol=1e-8)
    assert (rho_dot < 0).all()
    # C^1 at T: the derivative tends to 0 from the left and is 0 after.
    assert abs(performance.exponential(np.array([1.999999]), **kw)[1][0]) < 1e-12
    assert performance.exponential(np.array([2.0, 3.0]), **kw)[1].tolist() == [0.0, 0.0]


def test_power_closed_form_and_derivative():
    kw = dict(span=8.0, rho_inf=1.0, T=2.0, k=3.0)
    t = np.array([0.0, 0.5, 2.0, 4.0])
    rho, rho_dot = performance.power(t, **kw)
    np.testing.assert_allclose(rho, [9.0, 8 * 0.75**3 + 1, 1.0, 1.0])
    np.testing.assert_allclose(rho_dot, [-12.0, -12.0 * 0.75**2, 0.0, 0.0])
    tt = np.linspace(0.01, 1.99, 99)
    h = 1e-6
    fd = (performance.power(tt + h, **kw)[0] - performance.power(tt - h, **kw)[0]) / (2 * h)
    np.testing.assert_allclose(performance.power(tt, **kw)[1], fd, rtol=1e-6)
