"""The event-segmented period map against the independent SciPy/DOP853 reference, and its
forward-mode derivatives (monodromy, ∂y(T)/∂ω̄) against finite differences and against the
variational equations."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    LOOSE,
    ORBITS,
    TIGHT,
    central_difference,
    end_state,
    grazing_load,
    linear_model,
    period_jacobians,
    ref,
    reference_model,
    rel_err,
    to_ref,
)

import hypoid_jax as hj


def _linear_state(model):
    x, v = ref.linear_response(to_ref(model), 0.0)
    return [float(x), float(v)]


def _grazing_case(eps):
    model = linear_model(0.8, grazing_load(0.8) * (1 - eps))
    return model, _linear_state(model)


# (name, model, y0): orbits of every regime, transients, many switches, grazing.
CASES = [(name, reference_model(w), y0) for name, (w, y0) in ORBITS.items()] + [
    ("one_switch", reference_model(1.0), [1.3, 0.0]),
    ("three_switches", reference_model(1.0), [-2.0, 1.0]),
    ("rattle_11_switches", reference_model(0.3), [0.0, 6.0]),
    ("rattle_16_switches", reference_model(0.2), [-8.0, 0.0]),
    ("from_gap", reference_model(0.5), [0.2, -0.4]),
    ("graze_dip_1e-3", *_grazing_case(1e-3)),
    ("graze_dip_1e-5", *_grazing_case(1e-5)),
    ("graze_miss_1e-3", *_grazing_case(-1e-3)),
    ("linear", linear_model(1.3), [2.0, 0.1]),
    ("on_drive_surface_leaving", reference_model(1.0), [1.0, -0.3]),
    ("on_drive_surface_entering", reference_model(1.0), [1.0, 0.3]),
    ("on_back_surface_entering", reference_model(1.0), [-1.0, -0.3]),
]
IDS = [c[0] for c in CASES]


@pytest.fixture(scope="module")
def references():
    """The SciPy period map (with Φ and dy/dω̄) of every case, computed once."""
    return {
        name: ref.period_map(to_ref(m), y0, sensitivity=True, max_step=0.05)
        for name, m, y0 in CASES
    }


@pytest.mark.parametrize("name, model, y0", CASES, ids=IDS)
def test_period_map_matches_scipy(name, model, y0, references):
    want = references[name]
    flow, phi, dw = period_jacobians(model, jnp.asarray(y0), TIGHT)
    assert flow.result == hj.RESULTS.successful
    n = int(flow.n_switches)
    assert n == want.n_switches, (n, want.switch_regions)
    assert np.asarray(flow.switch_region[:n]).tolist() == want.switch_regions
    assert int(flow.initial_region) == want.initial_region
    assert np.all(np.isinf(np.asarray(flow.switch_phase[n:])))
    w = float(model.w)
    np.testing.assert_allclose(flow.switch_phase[:n], np.array(want.switch_times) * w, atol=1e-8)
    np.testing.assert_allclose(flow.y, want.y, rtol=0, atol=1e-9)
    assert rel_err(phi, want.monodromy) < 1e-9
    assert rel_err(dw, want.dy_dw) < 1e-9


def test_case_coverage(references):
    """The cases really visit what their names claim (a guard on the test table itself)."""
    counts = {name: r.n_switches for name, r in references.items()}
    assert counts["rattle_16_switches"] == 16 and counts["rattle_11_switches"] == 11
    assert counts["graze_dip_1e-3"] == 2 and counts["graze_dip_1e-5"] == 2
    assert counts["graze_miss_1e-3"] == 0 and counts["linear"] == 0
    dip = np.diff(references["graze_dip_1e-5"].switch_times)[0]
    assert dip < 0.05  # the dip below X = 1 is shorter than one solver step would be
    assert {-1, 0, 1} <= set(references["rattle_16_switches"].switch_regions)


def test_scipy_reference_steps_do_not_matter(references):
    """The reference does not depend on its step cap (the grazing check does its job).

    Near grazing Φ is only determined to about δX/|X'| at the switches (the switch time's
    error enters Φ to first order), hence 1e-9 on Φ, still below what the tests ask of it.
    """
    for name, m, y0 in CASES:
        free = ref.period_map(to_ref(m), y0, monodromy=True)
        want = references[name]
        assert free.switch_regions == want.switch_regions, name
        np.testing.assert_allclose(free.y, want.y, rtol=0, atol=1e-11, err_msg=name)
        assert rel_err(free.monodromy, want.monodromy) < 1e-9, name


def test_scipy_reference_field_and_samples():
    """The reference's own field and dense samples against JAX's field and the closed form."""
    model = reference_model(1.3)
    p = to_ref(model)
    rng = np.random.default_rng(1)
    for tau, x, v in rng.uniform([0, -3, -2], [5, 3, 2], (6, 3)):
        want = float(hj.acceleration(model, float(model.w) * tau, np.array([x, v])))
        assert ref.vector_field(tau, np.array([x, v]), p)[1] == pytest.approx(want, abs=1e-13)
    lin = to_ref(linear_model(1.3))
    s = [float(v) for v in ref.linear_response(lin, 0.0)]
    tau = np.linspace(0, lin.period, 17)
    sampled = ref.flow(lin, s, lin.period, t_eval=tau)
    x, v = ref.linear_response(lin, tau)
    np.testing.assert_allclose(sampled.y_eval, np.stack([x, v], -1), rtol=0, atol=1e-9)
    fine = ref.linear_response(lin, np.linspace(0, lin.period, 200001))[0]
    assert sampled.x_max == pytest.approx(fine.max(), abs=1e-9)
    assert sampled.x_min == pytest.approx(fine.min(), abs=1e-9)


# -- derivatives ----------------------------------------------------------------------------
FD_CASES = [c for c in CASES if c[0] in ORBITS or c[0] in ("three_switches", "rattle_11_switches")]


@pytest.mark.parametrize("integrator", [TIGHT, LOOSE], ids=["rtol1e-12", "rtol1e-10"])
@pytest.mark.parametrize("name, model, y0", FD_CASES, ids=[c[0] for c in FD_CASES])
def test_jacfwd_matches_finite_differences(name, model, y0, integrator):
    """Φ = ∂y(T)/∂s and ∂y(T)/∂ω̄ by jacfwd against Richardson-extrapolated central
    differences of the same period map (steps 1e-3 and ω̄·1e-3, truncation O(h⁴))."""
    flow, phi, dw = period_jacobians(model, jnp.asarray(y0), integrator)
    w = float(model.w)
    fd_s = central_difference(lambda s: end_state(model, s, integrator), y0, 1e-3)
    fd_w = central_difference(
        lambda v: end_state(model.with_w(float(v[0])), y0, integrator), [w], 1e-3 * w
    )[:, 0]
    assert rel_err(phi, fd_s) < 1e-7
    assert rel_err(dw, fd_w) < 1e-7


@pytest.mark.parametrize("integrator", [TIGHT, LOOSE], ids=["rtol1e-12", "rtol1e-10"])
@pytest.mark.parametrize("name, model, y0", FD_CASES, ids=[c[0] for c in FD_CASES])
def test_jacfwd_matches_variational_equations(name, model, y0, integrator, references):
    flow, phi, dw = period_jacobians(model, jnp.asarray(y0), integrator)
    want = references[name]
    tol = 1e-9 if integrator is TIGHT else 1e-7
    assert rel_err(phi, want.monodromy) < tol
    assert rel_err(dw, want.dy_dw) < tol
    # The monodromy of any flow, periodic or not, has det Φ = exp(−2ζT) (divergence −2ζ).
    det = np.linalg.det(np.asarray(phi))
    assert det == pytest.approx(np.exp(-2 * float(model.zeta) * float(model.period)), abs=tol)


def test_monodromy_continuous_through_grazing():
    """fb is continuous, so Φ has no jump when a contact loss appears (saltation = I): as the
    dip below X = 1 shrinks, Φ tends to the linear (no-contact-loss) e^{AT}, at the rate
    √depth of the dip's duration (a grazing bifurcation), matching the reference throughout."""
    from scipy.linalg import expm

    load = grazing_load(0.8)
    zeta, period = 0.05, 2 * np.pi / 0.8
    phi_linear = expm(np.array([[0.0, 1.0], [-1.0, -2 * zeta]]) * period)
    gaps = []
    for eps in (1e-3, 1e-5):
        model = linear_model(0.8, load * (1 - eps))
        y0 = _linear_state(model)
        flow, phi, _ = period_jacobians(model, jnp.asarray(y0), TIGHT)
        assert int(flow.n_switches) == 2
        assert rel_err(phi, ref.monodromy(to_ref(model), y0, max_step=0.05)) < 1e-9
        gaps.append(np.max(np.abs(np.asarray(phi) - phi_linear)))
    assert 7 < gaps[0] / gaps[1] < 13  # √(1e-3/1e-5) = 10
    model = linear_model(0.8, load * (1 + 1e-5))  # just no contact loss: exactly e^{AT}
    flow, phi, _ = period_jacobians(model, jnp.asarray(_linear_state(model)), TIGHT)
    assert int(flow.n_switches) == 0
    np.testing.assert_allclose(phi, phi_linear, rtol=0, atol=1e-10)


def test_start_on_surface_at_rest():
    """X = 1, X' = 0 with the load pushing into contact (a rest state on the flank).

    region_of calls this state separated (it looks at the velocity only); the segment must
    still leave the gap at once instead of drifting through the flank without stiffness
    (before the fix the state after one period was off by 15)."""
    model, y0 = reference_model(0.5), [1.0, 0.0]
    want = ref.period_map(to_ref(model), y0, monodromy=True)
    assert want.initial_region == 1
    flow, phi, _ = period_jacobians(model, jnp.asarray(y0), TIGHT)
    assert flow.result == hj.RESULTS.successful
    np.testing.assert_allclose(flow.y, want.y, rtol=0, atol=1e-9)
    # The zero-length gap segment at θ = 0 lasts ~√ulp, which Φ feels at that level.
    assert rel_err(phi, want.monodromy) < 1e-8


@pytest.mark.parametrize("depth", [3e-6, 1e-7, 1e-8])
def test_very_shallow_grazing_dip_is_detected(depth):
    """A dip through X = 1 far shallower than one step's reach (the step control approaches
    every low minimum of the distance to the surface step by step)."""
    model, y0 = _grazing_case(depth)
    want = ref.period_map(to_ref(model), y0, monodromy=True, max_step=0.05)
    flow, phi, _ = period_jacobians(model, jnp.asarray(y0), TIGHT)
    assert want.n_switches == 2
    assert int(flow.n_switches) == 2
    # Both codes locate two switches of a near-double root (separation ~√depth), which
    # costs digits of Φ as the dip gets shallower: measured 3.2e-13/√depth at all three
    # depths (1.8e-10, 1.0e-9, 3.2e-9), so the bound is that law with a factor 3 to spare.
    assert rel_err(phi, want.monodromy) < 1e-12 / np.sqrt(depth)


def test_back_flank_dip_is_seen_with_the_default_tolerances():
    """A back-flank dip 1.9e-4 deep and 0.039 rad long, on an orbit of the reference set's
    frequency-response curve (ω̄ 0.594392, next to its back-flank grazing), that the default
    step control stepped over: its two-root cap stepped to the quadratic model's bottom,
    made far from the dip, and that step ended past the dip's exit (2 switches, the end
    state off by 1.4e-5). The default integrator must see the dip as the SciPy reference
    does."""
    model = reference_model(0.5943924725942021)
    y0 = [-0.391899312211871, 0.7928002448828413]
    want = ref.period_map(to_ref(model), y0, max_step=0.05)
    flow = hj.period_map(model, jnp.asarray(y0))
    assert want.n_switches == 4
    assert int(flow.n_switches) == 4
    assert int(np.sum(np.asarray(flow.switch_region)[:4] == -1)) == 1  # into back contact
    np.testing.assert_allclose(flow.y, want.y, rtol=0, atol=1e-8)
