"""Response measures of an orbit (integrals and extremes gathered by the solver, extremes
refined on the orbit) against a dense (8192-point) sampling of the independent SciPy
reference orbit."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import ORBITS, ref, reference_model, to_ref

import hypoid_jax as hj

DENSE = 8192


def _dense_reference(model, s):
    p = to_ref(model)
    tau = np.arange(DENSE) * p.period / DENSE
    r = ref.flow(p, s, p.period, t_eval=tau)
    x = r.y_eval[:, 0]
    kappa = np.asarray(model.kappa(jnp.asarray(float(model.w) * tau)))
    force = kappa * np.where(x > 1, x - 1, np.where(x < -1, x + 1, 0.0))
    k = np.argmax(force)
    a, b, c = force[k - 1], force[k], force[(k + 1) % DENSE]
    curvature = 2 * b - a - c
    peak = b + 0.125 * (a - c) ** 2 / curvature if curvature > 0 else b  # parabola vertex
    spectrum = np.abs(2 * np.fft.rfft(x) / DENSE)
    return r, x, peak, spectrum


@pytest.mark.parametrize("name", list(ORBITS))
def test_measures_match_a_dense_reference_orbit(name):
    w, s = ORBITS[name]
    model = reference_model(w)
    r, x, force_peak, spectrum = _dense_reference(model, s)
    m = hj.measure_orbit(model, jnp.asarray(s), 1)
    # measured: extremes and force peak ≤ 7e-11, mean and RMS ≤ 3e-11, harmonics ≤ 6e-10
    assert float(m.x_max) == pytest.approx(r.x_max, abs=1e-9)
    assert float(m.x_min) == pytest.approx(r.x_min, abs=1e-9)
    # the force maximum is located on the orbit, not read off the step ends
    assert float(m.force_max) == pytest.approx(force_peak, rel=1e-9, abs=1e-12)
    assert float(m.mean) == pytest.approx(np.mean(x), abs=1e-9)
    assert float(m.rms) == pytest.approx(np.sqrt(np.mean((x - x.mean()) ** 2)), rel=1e-9)
    np.testing.assert_allclose(np.asarray(m.harmonics)[1:], spectrum[1:8], atol=1e-8)
