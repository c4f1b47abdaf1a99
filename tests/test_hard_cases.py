"""The named hard-case table: values against a 60-digit reference, gradients finite."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit._conductor import conductor_sp_divided
from helpers import critical_cos, hard_cases, reference, reference_with_tolerance

DTYPES = {"float32": 1e-6, "float64": 1e-12}
POLARIZATIONS = ("unpolarized", "s", "p")


def _evaluate(model, cases, polarization, dtype):
    args = [jnp.asarray(x, dtype=dtype) for x in (cases.cos, cases.n, cases.k, cases.n_i)]
    if model == "dielectric":
        c, n, _, n_i = args
        return ff.dielectric(c, n, n_i=n_i, polarization=polarization)
    c, n, k, n_i = args
    if model == "conductor, divided form":  # the form of the one-curve fit
        r_s, r_p = conductor_sp_divided(c, n, k, n_i)
        return {"s": r_s, "p": r_p, "unpolarized": 0.5 * (r_s + r_p)}[polarization]
    return ff.conductor(c, n, k, n_i=n_i, polarization=polarization)


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("model", ["dielectric", "conductor", "conductor, divided form"])
def test_values_match_mpmath(model, dtype, polarization):
    with_k = model != "dielectric"
    cases = hard_cases(dtype, with_k)
    ref, tol = reference_with_tolerance(dtype, with_k, polarization, DTYPES[dtype])
    got = np.asarray(_evaluate(model, cases, polarization, dtype))
    assert got.dtype == np.dtype(dtype)
    assert np.all(np.isfinite(got))
    assert np.all((got >= 0) & (got <= 1))
    err = np.abs(got.astype(np.float64) - ref)
    bad = np.flatnonzero(err > tol)
    detail = [
        (cases.cos[i], cases.n[i], cases.k[i], cases.n_i[i], got[i], ref[i], tol[i])
        for i in bad[:5]
    ]
    assert bad.size == 0, f"{bad.size} of {len(cases)} points off: {detail}"


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("model", ["dielectric", "conductor"])
def test_gradients_finite_everywhere(model, dtype, polarization):
    cases = hard_cases(dtype, model == "conductor")
    args = [jnp.asarray(x, dtype=dtype) for x in (cases.cos, cases.n, cases.k, cases.n_i)]
    if model == "dielectric":

        def total(c, n, k, n_i):
            return ff.dielectric(c, n, n_i=n_i, polarization=polarization).sum()
    else:

        def total(c, n, k, n_i):
            return ff.conductor(c, n, k, n_i=n_i, polarization=polarization).sum()

    grads = jax.grad(total, argnums=(0, 1, 2, 3))(*args)
    for name, g in zip(("cos", "n", "k", "n_i"), grads, strict=True):
        bad = np.flatnonzero(~np.isfinite(np.asarray(g)))
        assert bad.size == 0, f"d/d{name} not finite at {bad.size} points, e.g. index {bad[:3]}"


def test_hard_case_table_covers_the_issue():
    """The table holds every named value, critical-angle neighbours included."""
    cases = hard_cases("float64", True)
    assert {1e3, 3.0, 0.5, 1e-6, 1e-12, 0.0} <= set(cases.k.tolist())
    assert {1.0, 1.33, 1.5} == set(cases.n_i.tolist())
    glass_to_air = (cases.n == 1.0) & (cases.n_i == 1.5) & (cases.k == 0.0)
    crit = np.sqrt(1 - (1 / 1.5) ** 2)
    cosines = cases.cos[glass_to_air]
    assert np.any(np.abs(cosines - crit) < 1e-15)
    assert np.any((cosines - crit > 5e-10) & (cosines - crit < 2e-9))
    assert np.any((crit - cosines > 5e-10) & (crit - cosines < 2e-9))
    assert len(cases) > 1000


def _own_g2_re(c, n, n_i, dtype) -> np.ndarray:
    """Re(g**2) at k = 0 as :func:`ff.conductor` computes it, in ``dtype``."""
    from fresnel_fit._conductor import _relative_index
    from fresnel_fit._dielectric import stable_difference_of_c2

    c, n, n_i = (jnp.asarray(x, dtype) for x in (c, n, n_i))
    d, a, _ = _relative_index(n, jnp.zeros_like(n), n_i)
    return np.asarray(stable_difference_of_c2(c * c, d, a))


def _exact_critical_points(dtype, count: int = 3) -> list[tuple]:
    """(cos, n) with k = 0 and n_i = 1 where :func:`ff.conductor`'s Re(g**2) is exactly 0 in
    ``dtype`` (computed as it computes it)."""
    found = []
    zero, one = dtype(0), dtype(1)
    for n in np.linspace(0.3, 0.95, 200).astype(dtype):
        c0 = dtype(np.sqrt(1 - float(n) ** 2))
        for c in (c0, np.nextafter(c0, zero), np.nextafter(c0, one)):
            if float(_own_g2_re(c, n, one, dtype)) == 0.0:
                found.append((c, n))
        if len(found) >= count:
            return found
    raise AssertionError("no exact critical angle found")


def _tolerance(c, n, n_i, dtype, polarization: str) -> float:
    """The hard-case table's tolerance at k = 0: the absolute one, or 4x the change of the
    reference for one ulp of cos, n or n_i, where R is ill-conditioned (helpers)."""
    want = reference(float(c), float(n), 0.0, float(n_i), polarization)
    moved = [(x, n, n_i) for x in (np.nextafter(c, dtype(0)), np.nextafter(c, dtype(1)))]
    moved += [(c, x, n_i) for x in (np.nextafter(n, dtype(0)), np.nextafter(n, dtype(2)))]
    moved += [(c, n, x) for x in (np.nextafter(n_i, dtype(0)), np.nextafter(n_i, dtype(2)))]
    change = max(
        abs(reference(float(x), float(y), 0.0, float(z), polarization) - want) for x, y, z in moved
    )
    return max(DTYPES[np.dtype(dtype).name], 4 * change)


def _value_and_grads(dtype, polarization, c, n, k, n_i):
    """R and its four derivatives at each cosine, from one program."""

    def f(c, n, k, n_i):
        return ff.conductor(c, n, k, n_i=n_i, polarization=polarization)

    value_and_grad = jax.vmap(jax.value_and_grad(f, argnums=(0, 1, 2, 3)), (0, None, None, None))
    value, grads = value_and_grad(jnp.asarray(c, dtype), dtype(n), dtype(k), dtype(n_i))
    return np.asarray(value), [np.asarray(g) for g in grads]


def _where_one_flat(value, grads) -> None:
    """Where a program's R is 1 (total internal reflection as it computed Re g**2: XLA may
    round a product differently in a derivative's program than in the value's), its
    derivatives in cos, n and n_i are 0; every derivative is finite."""
    one = value == 1
    for name, g in zip(("cos", "n", "n_i"), (grads[0], grads[1], grads[3]), strict=True):
        np.testing.assert_array_equal(g[one], 0.0, err_msg=f"d/d{name} where R = 1")
    assert all(np.all(np.isfinite(g)) for g in grads)


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_exactly_at_the_critical_angle(dtype, polarization):
    """g = 0 to the last bit (k = 0, eta < 1): R = 1, gradients finite (0 in cos, n and n_i
    where R = 1), and the neighbouring angles within tolerance of the reference. Without
    the floor added to W**2 there, W and U both vanish and the derivatives are 0 / 0."""
    for c, n in _exact_critical_points(dtype):
        args = [jnp.asarray(x, dtype) for x in (c, n, 0.0, 1.0)]
        assert float(ff.conductor(*args[:3], n_i=args[3], polarization=polarization)) == 1.0
        _where_one_flat(*_value_and_grads(dtype, polarization, [c], n, 0.0, 1.0))
        for cc in (np.nextafter(c, dtype(0)), np.nextafter(c, dtype(1))):
            got = float(ff.conductor(dtype(cc), dtype(n), dtype(0), polarization=polarization))
            want = reference(float(cc), float(n), 0.0, 1.0, polarization)
            tol = _tolerance(cc, n, dtype(1), dtype, polarization)
            assert got == pytest.approx(want, abs=tol), (cc, n)


@pytest.mark.parametrize("polarization", POLARIZATIONS)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_next_to_the_critical_angle(dtype, polarization):
    """The 41 cosines nearest the critical one, k = 0: R within the hard-case tolerance of the
    reference on both sides, 1 exactly on one; where R = 1 its derivatives in cos, n and n_i
    are 0 (without the pin and the dropped derivatives: R = 1 - 1e-7 and dR/dcos ~ 1e4 in
    float64 there)."""
    for n, n_i in ((0.01, 1.0), (1.0, 1.5), (1.0, 1.33), (0.999, 1.0)):
        n, n_i = dtype(n), dtype(n_i)
        c = [dtype(critical_cos(float(n), float(n_i), np.float64))]
        for _ in range(20):
            c = [np.nextafter(c[0], dtype(0)), *c, np.nextafter(c[-1], dtype(1))]
        c = np.array(c, dtype)
        got = np.asarray(
            ff.conductor(jnp.asarray(c), n, dtype(0), n_i=n_i, polarization=polarization)
        )
        assert 0 < np.sum(got == 1) < len(c)  # both sides
        value, grads = _value_and_grads(dtype, polarization, c, n, 0.0, n_i)
        _where_one_flat(value, grads)
        for x, r, v in zip(c, got, value, strict=True):
            want = reference(float(x), float(n), 0.0, float(n_i), polarization)
            tol = _tolerance(x, n, n_i, dtype, polarization)
            assert r == pytest.approx(want, abs=tol) and v == pytest.approx(want, abs=tol), x
