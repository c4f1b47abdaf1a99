"""Conventions, references, gradients and invariants of the core models."""

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import fresnel_fit as ff
from helpers import critical_cos, reference, reference_k_slope, smooth_points

POLARIZATIONS = ("unpolarized", "s", "p")


# --- conventions ---------------------------------------------------------------------------
@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_index_matching_is_zero_at_every_angle(polarization, dtype):
    c = jnp.linspace(0, 1, 101, dtype=dtype)
    for n in (1.0, 1.33, 1.5):
        d = ff.dielectric(c, n, n_i=n, polarization=polarization)
        m = ff.conductor(c, n, 0.0, n_i=n, polarization=polarization)
        assert np.all(np.asarray(d) == 0) and np.all(np.asarray(m) == 0)


@pytest.mark.parametrize("polarization", POLARIZATIONS)
def test_grazing_incidence_reflects_everything(polarization):
    for n, k, n_i in [(1.5, 0.0, 1.0), (1.0, 0.0, 1.5), (0.2, 3.0, 1.0), (1 + 1e-9, 0.0, 1.0)]:
        assert float(ff.conductor(0.0, n, k, n_i=n_i, polarization=polarization)) == 1.0
        if k == 0:
            assert float(ff.dielectric(0.0, n, n_i=n_i, polarization=polarization)) == 1.0


@pytest.mark.parametrize("polarization", POLARIZATIONS)
def test_total_internal_reflection_is_exactly_one(polarization):
    crit = float(ff.critical_angle(1.5, 1.0))
    theta = jnp.linspace(crit, math.pi / 2, 50)
    r = ff.dielectric(jnp.cos(theta[1:]), 1.0, n_i=1.5, polarization=polarization)
    assert np.all(np.asarray(r) == 1.0)
    grads = jax.grad(
        lambda c, n, ni: ff.dielectric(c, n, n_i=ni, polarization=polarization).sum(),
        argnums=(0, 1, 2),
    )(jnp.cos(theta[1:]), 1.0, 1.5)
    assert all(np.all(np.asarray(g) == 0) for g in grads)


#: Lossless media of lower index (n, n_i): much lower (where the conductor's rounding under
#: total internal reflection was largest), half, water and glass to air, close to matching.
TIR_MEDIA = ((0.01, 1.0), (0.05, 1.0), (0.5, 1.0), (1.0, 1.33), (1.0, 1.5), (0.999, 1.0))


def _beyond_the_critical_angle(n: float, n_i: float, dtype) -> np.ndarray:
    """Cosines from grazing to within 1e-10 (float64) or 1e-6 (float32) of the critical
    cosine, relative, rounded to ``dtype``: a few hundred ulps or more inside."""
    crit = critical_cos(float(dtype(n)), float(dtype(n_i)), np.float64)
    closest = 1e-10 if dtype == np.float64 else 1e-6
    u = np.concatenate([np.geomspace(closest, 1, 60), np.random.default_rng(5).random(200)])
    return np.unique((crit * (1 - u)).astype(dtype))


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_conductor_total_internal_reflection_is_exactly_one(dtype, polarization):
    """k = 0, n < n_i, beyond the critical angle: R = 1 exactly, as the reference gives, and
    its derivatives in cos, n and n_i exactly 0, as ff.dielectric's. Without the pin and the
    dropped derivatives, float32 R was off by up to 8e-7 at a third of such points, and
    dR/dcos was -107 at cos = 0.99994, n = 0.01 (p); float64 dR/dcos reached 1e4."""

    rows = []
    for n, n_i in TIR_MEDIA:
        c = _beyond_the_critical_angle(n, n_i, dtype)
        if n == 0.01:
            c = np.append(c, dtype(0.99994))
        rows += [(x, dtype(n), dtype(n_i)) for x in c]
    c, n, n_i = (np.array(col, dtype) for col in zip(*rows, strict=True))
    want = [reference(float(x), float(y), 0.0, float(z), polarization) for x, y, z in rows]
    assert want == [1.0] * len(rows)  # the reference is exactly 1 there too

    def f(c, n, n_i):
        return ff.conductor(c, n, jnp.zeros_like(c), n_i=n_i, polarization=polarization)

    got = f(c, n, n_i)
    grads = jax.vmap(jax.grad(f, argnums=(0, 1, 2)))(c, n, n_i)
    for i in np.flatnonzero(np.asarray(got) != 1)[:1]:
        raise AssertionError(f"R = {got[i]} at cos = {c[i]}, n = {n[i]}, n_i = {n_i[i]}")
    for name, g in zip(("cos", "n", "n_i"), grads, strict=True):
        for i in np.flatnonzero(np.asarray(g) != 0)[:1]:
            raise AssertionError(f"d/d{name} = {g[i]} at cos = {c[i]}, n = {n[i]}, n_i = {n_i[i]}")


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_conductor_derivative_in_k_at_zero_is_the_references(dtype, polarization):
    """dR/dk at k = 0 is the reference's one-sided derivative: negative under total internal
    reflection (absorption in the evanescent wave lowers R linearly in k), which the zero
    derivatives in cos, n and n_i there leave alone; 0 below the critical angle."""
    rtol = 1e-5 if dtype == np.float32 else 1e-12
    beyond = [(0.3, 1.0, 1.5), (0.5, 0.05, 1.0), (0.7, 0.5, 1.0), (0.99994, 0.01, 1.0)]
    below = [(0.9, 1.0, 1.5), (0.5, 1.5, 1.0), (0.2, 0.5, 0.4)]
    c, n, n_i = (np.array(col, dtype) for col in zip(*(beyond + below), strict=True))
    got = jax.vmap(
        jax.grad(lambda c, n, k, n_i: ff.conductor(c, n, k, n_i=n_i, polarization=polarization), 2)
    )(c, n, np.zeros_like(c), n_i)
    for i, (x, y, z) in enumerate(zip(c, n, n_i, strict=True)):
        want = reference_k_slope(float(x), float(y), float(z), polarization)
        assert (want < -0.1) == (i < len(beyond))
        assert float(got[i]) == pytest.approx(want, rel=rtol, abs=1e-12), (x, y, z)


def test_cos_is_clamped():
    assert float(ff.dielectric(1.2, 1.5)) == float(ff.dielectric(1.0, 1.5))
    assert float(ff.dielectric(-0.3, 1.5)) == 1.0
    assert float(ff.schlick(-0.3, 0.04)) == 1.0


@pytest.mark.parametrize(
    ("call", "why"),
    [
        (lambda: ff.dielectric(0.5, 0.0), "n = 0"),
        (lambda: ff.dielectric(0.5, -1.5), "n < 0"),
        (lambda: ff.dielectric(0.5, 1.5, n_i=0.0), "n_i = 0"),
        (lambda: ff.conductor(0.5, 1.5, -0.1), "k < 0"),
        (lambda: ff.conductor(0.5, -0.2, 3.0), "n < 0"),
        (lambda: ff.schlick(0.5, 1.2), "f0 > 1"),
        (lambda: ff.schlick(0.5, -0.1), "f0 < 0"),
        (lambda: ff.schlick(0.5, 0.04, f90=1.5), "f90 > 1"),
        (lambda: ff.f0_from_ior(-1.0), "n < 0"),
        (lambda: ff.ior_from_f0(1.5), "f0 > 1"),
        (lambda: ff.metallic_f0(0.5, 1.5), "metallic > 1"),
        (lambda: ff.diffuse_color(-0.5, 0.5), "base_color < 0"),
        (lambda: ff.energy_split(0.5, 0.04, 2.0)[1], "metallic > 1"),
        (lambda: ff.critical_angle(1.0, 1.5), "no critical angle"),
    ],
)
def test_outside_the_domain_is_nan(call, why):
    assert np.isnan(float(call())), why


def test_polarization_name_is_checked():
    with pytest.raises(ValueError, match="polarization must be one of"):
        ff.dielectric(0.5, 1.5, polarization="te")
    with pytest.raises(ValueError, match="'x'"):
        ff.conductor(0.5, 1.5, 1.0, polarization="x")


# --- dtype, broadcasting, transformations --------------------------------------------------
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_dtype_follows_inputs(dtype):
    c = jnp.linspace(0, 1, 5, dtype=dtype)
    outputs = [
        ff.schlick(c, 0.04),
        ff.dielectric(c, 1.5),
        ff.conductor(c, 0.2, 3.0, polarization="s"),
        ff.f0_from_ior(c + 1, 0.5),
        ff.ior_from_f0(c * 0.5),
        ff.metallic_f0(c, 0.5),
        ff.diffuse_color(c, 0.5),
        *ff.energy_split(c, 0.04, 0.5),
        ff.critical_angle(2.0, c + 0.5),
        ff.refract(jnp.stack([c, c, -c], axis=-1), jnp.array([0.0, 0.0, 1.0], dtype), 0.7),
    ]
    assert all(o.dtype == dtype for o in outputs)


def test_broadcasting_like_numpy():
    c = jnp.linspace(0, 1, 7)[:, None]
    n = jnp.array([0.2, 1.1, 2.0])
    k = jnp.array([[3.0], [0.0], [0.5], [1.0], [2.0], [0.1], [0.0]])
    r = ff.conductor(c, n, k)
    assert r.shape == (7, 3)
    np.testing.assert_allclose(r[2, 1], ff.conductor(c[2, 0], n[1], k[2, 0]), rtol=1e-15)
    assert ff.schlick(c, jnp.array([1.0, 0.71, 0.29])).shape == (7, 3)


def test_vmap_and_jit_agree_with_direct_calls():
    c = jnp.linspace(0, 1, 11)
    n = jnp.linspace(0.5, 2.5, 11)
    k = jnp.linspace(0.0, 4.0, 11)
    direct = ff.conductor(c, n, k)
    mapped = jax.vmap(lambda ci, ni, ki: ff.conductor(ci, ni, ki))(c, n, k)
    jitted = jax.jit(lambda ci, ni, ki: ff.conductor(ci, ni, ki, polarization="unpolarized"))(
        c, n, k
    )
    np.testing.assert_array_equal(direct, mapped)
    np.testing.assert_array_equal(direct, jitted)


def test_retrace_guard():
    """Same shapes and dtypes, new values: one compilation per model, not one per call."""
    compiles = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(event)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        rng = np.random.default_rng(0)
        shape = (17, 3)  # a shape no other test uses
        for model in (
            lambda c, x: ff.dielectric(c, 1 + x),
            lambda c, x: ff.conductor(c, 0.5 + x, x, n_i=1.2),
            lambda c, x: ff.schlick(c, x / 2),
        ):
            before = len(compiles)
            for _ in range(5):
                model(rng.random(shape), rng.random(shape)).block_until_ready()
            assert len(compiles) - before == 1
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


def test_import_leaves_jax_configuration_alone():
    code = (
        "import jax; before = jax.config.jax_enable_x64; import fresnel_fit as ff; "
        "assert jax.config.jax_enable_x64 == before == False; "
        "assert ff.dielectric(0.5, 1.5).dtype == jax.numpy.float32; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"


# --- references ----------------------------------------------------------------------------
def test_schlick_matches_its_formula_and_is_exact_at_normal_incidence():
    c = np.linspace(0, 1, 21)
    for f0, f90 in [(0.04, 1.0), (0.9, 1.0), (0.3, 0.8)]:
        expected = [float(mpmath.mpf(f0) + (f90 - f0) * (1 - mpmath.mpf(x)) ** 5) for x in c]
        np.testing.assert_allclose(ff.schlick(c, f0, f90), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("n", "k", "n_i", "published", "digits"),
    [
        (1.5, 0.0, 1.0, 0.04, 2),  # glass: the F0 of the metallic workflow
        (1.333, 0.0, 1.0, 0.020, 3),  # water
        (2.417, 0.0, 1.0, 0.172, 3),  # diamond
    ],
)
def test_f0_against_published_values(n, k, n_i, published, digits):
    """Quoted F0 values (Real-Time Rendering, 4th ed., §9.5), to the digits they give."""
    assert round(float(ff.f0_from_ior(n, k, n_i=n_i)), digits) == published


def test_f0_from_ior_is_the_exact_normal_incidence_limit():
    for n, k, n_i in [(1.5, 0, 1), (0.2, 3.0, 1.0), (1e3, 1e3, 1.33), (0.05, 0.0, 1.5)]:
        assert float(ff.f0_from_ior(n, k, n_i=n_i)) == pytest.approx(
            reference(1.0, n, k, n_i), abs=1e-15
        )
        for pol in POLARIZATIONS:
            assert float(ff.conductor(1.0, n, k, n_i=n_i, polarization=pol)) == pytest.approx(
                float(ff.f0_from_ior(n, k, n_i=n_i)), abs=1e-15
            )


def test_ior_from_f0_inverts_f0_from_ior():
    n = jnp.linspace(1.0, 4.0, 50)
    for n_i in (1.0, 1.33):
        back = ff.ior_from_f0(ff.f0_from_ior(n * n_i, n_i=n_i), n_i=n_i)
        np.testing.assert_allclose(back, n * n_i, rtol=1e-12)
    assert float(ff.ior_from_f0(1.0)) == math.inf
    assert float(ff.ior_from_f0(0.0)) == 1.0
    for f0 in (0.0, 1.0):
        assert np.isfinite(float(jax.grad(lambda f: ff.ior_from_f0(f))(f0)))


def test_brewster_angle_zero_of_p():
    for n, n_i in [(1.5, 1.0), (1.0, 1.5), (2.4, 1.33)]:
        theta_b = math.atan(n / n_i)
        assert float(ff.dielectric(math.cos(theta_b), n, n_i=n_i, polarization="p")) < 1e-30


def test_critical_angle_and_refract():
    assert float(ff.critical_angle(1.5, 1.0)) == pytest.approx(math.asin(1 / 1.5), rel=1e-15)
    assert float(ff.critical_angle(1.33, 1.0)) == pytest.approx(math.radians(48.75346), abs=1e-6)
    g = jax.grad(lambda n: ff.critical_angle(1.5, n))
    assert np.isfinite(float(g(1.5))) and np.isfinite(float(g(2.0)))
    # refract at 45 degrees into glass
    incident = jnp.array([math.sqrt(0.5), 0.0, -math.sqrt(0.5)])
    t = ff.refract(incident, jnp.array([0.0, 0.0, 1.0]), 1 / 1.5)
    assert float(t[0]) == pytest.approx(math.sqrt(0.5) / 1.5, rel=1e-14)
    assert float(jnp.linalg.norm(t)) == pytest.approx(1.0, rel=1e-14)
    # beyond the critical angle: the zero vector, with finite gradient
    assert ff.refract(incident, jnp.array([0.0, 0.0, 1.0]), 1.5).tolist() == [0.0, 0.0, 0.0]
    crit = float(ff.critical_angle(1.5, 1.0))
    at_crit = jnp.array([math.sin(crit), 0.0, -math.cos(crit)])
    grad = jax.grad(lambda v: ff.refract(v, jnp.array([0.0, 0.0, 1.0]), 1.5).sum())(at_crit)
    assert np.all(np.isfinite(grad))


def test_metallic_workflow_ends():
    base = jnp.array([1.0, 0.71, 0.29])
    np.testing.assert_array_equal(ff.metallic_f0(base, 1.0), base)
    np.testing.assert_allclose(ff.metallic_f0(base, 0.0), 0.04, rtol=1e-15)
    np.testing.assert_array_equal(ff.diffuse_color(base, 1.0), 0.0)
    np.testing.assert_array_equal(ff.diffuse_color(base, 0.0), base)
    k_s, k_d = ff.energy_split(0.0, 0.04, 0.0)
    assert (float(k_s), float(k_d)) == (1.0, 0.0)


# --- gradients against finite differences --------------------------------------------------
def _central_difference(f, args, i, h=1e-6):
    up, down = list(args), list(args)
    step = h * np.maximum(1.0, np.abs(args[i]))
    up[i] = args[i] + step
    down[i] = args[i] - step
    return (np.asarray(f(*up)) - np.asarray(f(*down))) / (2 * step)


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("model", ["dielectric", "conductor"])
def test_gradients_match_finite_differences(model, polarization):
    c, n, k, n_i = smooth_points(with_k=model == "conductor")
    if model == "dielectric":

        def f(c, n, k, n_i):
            return ff.dielectric(c, n, n_i=n_i, polarization=polarization)
    else:

        def f(c, n, k, n_i):
            return ff.conductor(c, n, k, n_i=n_i, polarization=polarization)

    args = (c, n, k, n_i)
    grads = jax.grad(lambda *a: f(*a).sum(), argnums=(0, 1, 2, 3))(*args)
    for i, name in enumerate(("cos", "n", "k", "n_i")):
        if model == "dielectric" and name == "k":
            continue
        fd = _central_difference(f, args, i)
        np.testing.assert_allclose(grads[i], fd, rtol=1e-6, atol=1e-9, err_msg=f"d/d{name}")


def test_schlick_and_pbr_gradients_match_finite_differences():
    c = np.linspace(0.1, 0.9, 9)
    f0 = np.linspace(0.02, 0.95, 9)
    for argnum in (0, 1):
        g = jax.grad(lambda a, b: ff.schlick(a, b).sum(), argnums=argnum)(c, f0)
        fd = _central_difference(lambda a, b: ff.schlick(a, b), (c, f0), argnum)
        np.testing.assert_allclose(g, fd, rtol=1e-6)
    g = jax.grad(lambda f: ff.ior_from_f0(f).sum())(f0)
    np.testing.assert_allclose(g, _central_difference(ff.ior_from_f0, (f0,), 0), rtol=1e-6)


# --- properties (hypothesis) ---------------------------------------------------------------
cosines = st.floats(0.0, 1.0)
indices = st.floats(0.01, 10.0)
extinctions = st.floats(0.0, 10.0)
unit = st.floats(0.0, 1.0)


@settings(max_examples=300, deadline=None)
@given(c=cosines, n=indices, k=extinctions, n_i=st.floats(0.5, 3.0))
def test_reflectance_is_a_fraction(c, n, k, n_i):
    f32 = [np.float32(x) for x in (c, n, k, n_i)]
    # the documented NaN: an index matched to the last bit with 0 < k below the form's range
    beyond_range_64 = n == n_i and 0 < k < 1e-150 * n_i
    beyond_range_32 = f32[1] == f32[3] and 0 < f32[2] < 1e-15 * f32[3]
    for pol in POLARIZATIONS:
        r = float(ff.conductor(c, n, k, n_i=n_i, polarization=pol))
        assert 0.0 <= r <= 1.0 or (np.isnan(r) and beyond_range_64)
        r = float(ff.conductor(f32[0], f32[1], f32[2], n_i=f32[3], polarization=pol))
        assert 0.0 <= r <= 1.0 or (np.isnan(r) and beyond_range_32)
        r = float(ff.dielectric(c, n, n_i=n_i, polarization=pol))
        assert 0.0 <= r <= 1.0


@settings(max_examples=300, deadline=None)
@given(c=cosines, n=indices, k=extinctions, n_i=st.floats(0.5, 3.0))
def test_unpolarized_conductor_is_the_mean_of_s_and_p(c, n, k, n_i):
    """The unpolarised form (the parallelogram law: 1 + R_p / R_s = 2 W A / D_q) against the
    mean of R_s and R_p, which are computed from the squared denominators instead."""
    r = float(ff.conductor(c, n, k, n_i=n_i))
    means = _means_of_s_and_p_beside(lambda x, p: ff.conductor(x, n, k, n_i=n_i, polarization=p), c)
    beyond_range = n == n_i and 0 < k < 1e-150 * n_i  # the documented NaN, in all three
    assert min(means) - 1e-14 <= r <= max(means) + 1e-14 or (
        beyond_range and np.isnan([r, *means]).all()
    ), means


def _means_of_s_and_p_beside(model, c):
    """The mean of R_s and R_p at ``c`` and a few ulps either side: beside a critical angle
    R has an infinite slope, and two forms may agree only within its change there."""
    near = [c * (1 - 4e-16), c, min(c * (1 + 4e-16), 1.0)]
    return [0.5 * (float(model(x, "s")) + float(model(x, "p"))) for x in near]


@settings(max_examples=300, deadline=None)
@given(c=cosines, n=indices, n_i=st.floats(0.5, 3.0))
@example(c=0.7075188384102206, n=0.5, n_i=0.7075188384102206)  # 1.4e-14 off, at the cusp
def test_unpolarized_dielectric_is_the_mean_of_s_and_p(c, n, n_i):
    """The one-quotient unpolarised form against the mean of the two quotients."""
    r = float(ff.dielectric(c, n, n_i=n_i))
    means = _means_of_s_and_p_beside(lambda x, p: ff.dielectric(x, n, n_i=n_i, polarization=p), c)
    assert min(means) - 1e-14 <= r <= max(means) + 1e-14, means


@settings(max_examples=300, deadline=None)
@given(c=cosines, n=indices, n_i=st.floats(0.5, 3.0))
def test_s_reflects_at_least_as_much_as_p(c, n, n_i):
    r_s = float(ff.dielectric(c, n, n_i=n_i, polarization="s"))
    r_p = float(ff.dielectric(c, n, n_i=n_i, polarization="p"))
    assert r_s >= r_p - 1e-15


@settings(max_examples=300, deadline=None)
@given(c=cosines, n=indices, n_i=st.floats(0.5, 3.0))
def test_conductor_at_zero_k_is_dielectric(c, n, n_i):
    # Beside the critical angle R has an infinite slope: there the two forms agree within
    # the dielectric's change under a move of cos by a few ulps (as the hard cases allow).
    near = [c * (1 - 4e-16), c, min(c * (1 + 4e-16), 1.0)]
    for pol in POLARIZATIONS:
        conductor = float(ff.conductor(c, n, 0.0, n_i=n_i, polarization=pol))
        dielectric = [float(ff.dielectric(x, n, n_i=n_i, polarization=pol)) for x in near]
        assert min(dielectric) - 1e-13 <= conductor <= max(dielectric) + 1e-13, (pol, dielectric)


@settings(max_examples=200, deadline=None)
@given(n=indices, k=extinctions, n_i=st.floats(0.5, 3.0))
def test_normal_incidence_is_f0_and_schlick_is_exact_there(n, k, n_i):
    f0 = float(ff.f0_from_ior(n, k, n_i=n_i))
    r = float(ff.conductor(1.0, n, k, n_i=n_i))
    # the documented NaN beyond the form's range
    beyond_range = n == n_i and 0 < k < 1e-150 * n_i
    assert r == pytest.approx(f0, abs=1e-14) or (beyond_range and np.isnan(r))
    assert float(ff.schlick(1.0, f0)) == f0


@settings(max_examples=300, deadline=None)
@given(c=cosines, f0=unit, metallic=unit)
def test_energy_is_conserved(c, f0, metallic):
    k_s, k_d = ff.energy_split(c, f0, metallic)
    assert float(k_s) + float(k_d) <= 1.0 + 1e-15
    assert float(k_s) >= 0 and float(k_d) >= 0


@settings(max_examples=300, deadline=None)
@given(theta=st.floats(0.0, math.pi / 2), phi=st.floats(0.0, 2 * math.pi), eta=st.floats(0.2, 3))
def test_refract_obeys_snell_and_is_zero_exactly_under_tir(theta, phi, eta):
    incident = np.array(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), -math.cos(theta)]
    )
    normal = np.array([0.0, 0.0, 1.0])
    t = np.asarray(ff.refract(incident, normal, eta))
    k = 1 - eta**2 * (1 - math.cos(theta) ** 2)
    if k < 0:
        assert np.all(t == 0)
    else:
        assert np.linalg.norm(t) == pytest.approx(1.0, abs=1e-12)
        sin_t = math.hypot(t[0], t[1])
        assert sin_t == pytest.approx(eta * math.sin(theta), abs=1e-12)  # Snell
        assert t[2] <= 0  # transmitted into the far side


def test_conductor_float32_holds_for_radio_frequency_metals():
    """The homogeneous form's scale keeps float32 in range for |n + ik| up to ~1e5."""
    c = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    for n, k in ((3e4, 3e4), (1e5, 2e5), (2e-3, 5e-4)):
        got = np.asarray(ff.conductor(jnp.asarray(c, jnp.float32), np.float32(n), np.float32(k)))
        want = np.asarray(ff.conductor(jnp.asarray(c), n, k))
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-6)


def test_conductor_is_nan_where_the_index_is_matched_beyond_its_range():
    """|1 - eta**2| nonzero but below ~1e-16 (float32) is NaN, never a plausible number."""
    c = jnp.asarray([0.0, 1e-10, 0.5], jnp.float32)
    one = np.float32(1.0)
    assert np.all(np.isnan(ff.conductor(c, one, np.float32(1e-18))))
    np.testing.assert_array_equal(ff.conductor(c, one, np.float32(0.0)), 0.0)  # matched: R = 0
    assert np.all(np.isfinite(ff.conductor(c, one, np.float32(1e-12))))
    assert np.isnan(ff.conductor(0.5, 1.0, 1e-153))  # float64: below ~1e-151
    assert float(ff.conductor(0.0, 1.0, 1e-140)) == 1.0


def test_conductor_is_nan_where_the_index_is_matched_but_for_an_underflowing_k():
    """n = n_i and k so small that |1 - eta**2|**2 underflows to 0: beyond the range, NaN as
    documented, not the 0 of an exactly matched index, which was returned (with NaN
    derivatives) where the reference is 1: R ~ 1 for cos below ~ sqrt(2 k / n_i)."""
    cases = [(0.0, 1e-300, np.float64), (1e-200, 1e-300, np.float64)]
    cases += [(0.0, 1e-30, np.float32), (1e-20, 1e-30, np.float32)]
    for c, k, dtype in cases:
        c, k = dtype(c), dtype(k)
        assert reference(float(c), 1.0, float(k), 1.0) == pytest.approx(1.0, abs=1e-4)
        for pol in POLARIZATIONS:
            assert np.isnan(ff.conductor(c, dtype(1.0), k, polarization=pol)), (c, k, pol)
    assert np.all(np.isnan(ff.conductor(jnp.asarray([1e-150, 1e-140, 0.5]), 1.0, 1e-300)))
    for n in (1.0, 1.5):  # matched exactly: 0
        np.testing.assert_array_equal(ff.conductor(jnp.asarray([0.0, 0.5]), n, 0.0, n_i=n), 0.0)


def test_conductor_float32_holds_for_a_medium_of_much_lower_index():
    """|n + ik| down to ~3e-10 n_i in float32 (then NaN, never a plausible number)."""
    c = np.array([0.0, 0.3, 0.9, 1 - 1e-6, 1.0])
    for n, k in ((1e-5, 0.0), (1e-8, 1e-8), (2e-9, 0.0)):
        got = np.asarray(ff.conductor(jnp.asarray(c, jnp.float32), np.float32(n), np.float32(k)))
        want = np.asarray(ff.conductor(jnp.asarray(np.asarray(c, np.float32), np.float64), n, k))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    assert np.isnan(ff.conductor(np.float32(1.0), np.float32(1e-11), np.float32(0.0)))


def test_the_branch_free_form_of_g2_is_the_chosen_form_to_the_bit():
    """stable_difference_of_c2 (the conductor's loop) gives, for sin**2 = 1 - cos**2, exactly
    what stable_difference gives: c2 - (1 - eta**2) near index matching, eta**2 - sin**2 for
    a medium of much lower index, on both sides of the critical angle."""
    from fresnel_fit._dielectric import stable_difference, stable_difference_of_c2

    rng = np.random.default_rng(11)
    for dtype in (np.float32, np.float64):
        c2 = jnp.asarray(np.concatenate([rng.random(500), [0.0, 1.0]]), dtype)
        s2 = 1 - c2
        for one_minus_eta2 in (1e-7, -3e-4, 0.4, 0.9999, 1.0 - 1e-9, 7.5, -2.0):
            eta2 = dtype(1.0) - dtype(one_minus_eta2)  # rounded: the forms differ in the bits
            d = jnp.asarray(one_minus_eta2, dtype)
            e = jnp.asarray(eta2, dtype)
            np.testing.assert_array_equal(
                stable_difference_of_c2(c2, d, e), stable_difference(c2, d, e, s2)
            )


def test_lists_of_numbers_are_arrays():
    """[0.5, 1.0] means an array: jit had taken it for a pytree of scalars and failed with
    'Cannot determine dtype of [JitTracer...]'."""
    c = [0.5, 1.0]
    for fn, args in ((ff.dielectric, (1.5,)), (ff.conductor, (0.2, 3.0)), (ff.schlick, (0.04,))):
        np.testing.assert_array_equal(fn(c, *args), fn(np.asarray(c), *args))
