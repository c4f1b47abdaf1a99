"""Layer stacks against tmm (coh_tmm, inc_tmm, ellips), a 50-digit single-interface reference,
the single-interface models, finite differences and physical invariants.

Every case is evaluated at 16 points, padded to one number of media with zero-thickness
layers (``stack_cases.MEDIA``), through one jitted function and one jitted gradient, in
float64 under ``jax.enable_x64`` (and float32 where said).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
import tmm
from hypothesis import given, settings
from hypothesis import strategies as st

import fresnel_fit as ff
from fresnel_fit.stack._models import _intensities
from fresnel_fit.stack._waves import normal_parts
from stack_cases import (
    CASES,
    INCOHERENT_CASES,
    POINTS,
    Case,
    tmm_coherent,
    tmm_ellipsometry,
    tmm_incoherent,
)

tmm.tmm_core.opacity_warning = True  # tmm prints once when it clamps an opaque layer's phase

#: float64 agreement with tmm (the issue's bound).
TMM_ATOL = 1e-10


@jax.jit
def _everything(c, wl, n, d):
    """Amplitudes, R, T (s, p) and psi, Delta in one program per shape."""
    amp = ff.stack_amplitudes(c, wl, n, d)
    r = [ff.stack_reflectance(c, wl, n, d, polarization=p) for p in ("s", "p")]
    t = [ff.stack_transmittance(c, wl, n, d, polarization=p) for p in ("s", "p")]
    psi, delta = ff.ellipsometry(c, wl, n, d)
    return amp, r, t, psi, delta


def _arrays(case: Case, dtype=np.float64):
    cdtype = np.complex128 if dtype == np.float64 else np.complex64
    n, d = case.padded()
    return (
        case.cos.astype(dtype),
        case.wavelength_nm.astype(dtype),
        n.astype(cdtype),
        d.astype(dtype),
    )


def _unpadded(case: Case):
    n = np.broadcast_to(np.array(case.n, complex), (POINTS, len(case.n)))
    d = np.broadcast_to(np.array(case.d, float), (POINTS, len(case.d)))
    return case.cos, case.wavelength_nm, n, d


def _evaluate(case: Case, dtype=np.float64):
    amp, r, t, psi, delta = _everything(*_arrays(case, dtype))
    return amp, [np.asarray(x) for x in r], [np.asarray(x) for x in t], psi, delta


# --- against tmm ---------------------------------------------------------------------------
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_coherent_stacks_match_tmm(case):
    with jax.enable_x64(True):
        amp, r, t, _, _ = _evaluate(case)
        for j, (pol, r_amp, t_amp) in enumerate((("s", amp.r_s, amp.t_s), ("p", amp.r_p, amp.t_p))):
            ref = tmm_coherent(case, pol)
            np.testing.assert_allclose(np.asarray(r_amp), ref["r"], rtol=0, atol=TMM_ATOL)
            np.testing.assert_allclose(r[j], ref["R"], rtol=0, atol=TMM_ATOL)
            np.testing.assert_allclose(t[j], ref["T"], rtol=0, atol=TMM_ATOL)
            if np.max(np.abs(ref["t"])) < 1e-12:
                # an opaque layer, whose phase tmm clamps at Im(delta) = 35 (|t| about 1e-15):
                # here t decays with the layer (1e-37 for 1 um of tungsten)
                assert np.all(np.abs(np.asarray(t_amp)) < 1e-15)
            else:
                np.testing.assert_allclose(np.asarray(t_amp), ref["t"], rtol=0, atol=TMM_ATOL)


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_ellipsometry_matches_tmm(case):
    with jax.enable_x64(True):
        _, _, _, psi, delta = _evaluate(case)
        psi_tmm, delta_tmm = ff.stack.to_tmm(psi, delta)
        ref_psi, ref_delta = tmm_ellipsometry(case)
        np.testing.assert_allclose(psi_tmm, ref_psi, rtol=0, atol=TMM_ATOL)
        turn = np.angle(np.exp(1j * (delta_tmm - ref_delta)))  # the same angle mod 2 pi
        np.testing.assert_allclose(turn, 0, atol=TMM_ATOL)
        back_psi, back_delta = ff.stack.from_tmm(ref_psi, ref_delta)
        np.testing.assert_allclose(np.angle(np.exp(1j * np.radians(back_delta - delta))), 0,
                                   atol=TMM_ATOL)  # fmt: skip
        np.testing.assert_allclose(back_psi, psi, atol=1e-9)


@pytest.mark.parametrize("case", INCOHERENT_CASES, ids=lambda c: c.name)
def test_incoherent_stacks_match_tmm(case):
    with jax.enable_x64(True):
        args = _unpadded(case)
        for pol in ("s", "p"):
            r = ff.stack_reflectance(*args, polarization=pol, incoherent=case.incoherent)
            t = ff.stack_transmittance(*args, polarization=pol, incoherent=case.incoherent)
            ref_r, ref_t = tmm_incoherent(case, pol)
            np.testing.assert_allclose(np.asarray(r), ref_r, rtol=0, atol=TMM_ATOL)
            np.testing.assert_allclose(np.asarray(t), ref_t, rtol=0, atol=TMM_ATOL)


def test_an_incoherent_lossless_slab_is_the_sum_of_its_reflections():
    """A lossless slab in air: R = 2 R_1 / (1 + R_1), with R_1 one interface's R."""
    with jax.enable_x64(True):
        case = INCOHERENT_CASES[0]
        args = _unpadded(case)
        for pol in ("s", "p"):
            r = ff.stack_reflectance(*args, polarization=pol, incoherent=(True,))
            r1 = np.asarray(ff.dielectric(args[0], 1.5, polarization=pol))
            np.testing.assert_allclose(np.asarray(r), 2 * r1 / (1 + r1), rtol=1e-13)


# --- one interface ---------------------------------------------------------------------------
def _fresnel_mp(c: float, n0: float, index: complex) -> tuple[mpmath.mpc, mpmath.mpc]:
    """Textbook r_s, r_p (tmm's sign: r_p = -r_s at normal incidence) at 50 digits."""
    with mpmath.workdps(50):
        c_, n0_ = mpmath.mpf(c), mpmath.mpf(n0)
        big_n = mpmath.mpc(index.real, index.imag)
        cos_t = mpmath.sqrt(1 - (n0_ / big_n) ** 2 * (1 - c_ * c_))
        if mpmath.im(big_n * cos_t) < 0:  # the decaying wave
            cos_t = -cos_t
        r_s = (n0_ * c_ - big_n * cos_t) / (n0_ * c_ + big_n * cos_t)
        r_p = (big_n * c_ - n0_ * cos_t) / (big_n * c_ + n0_ * cos_t)
        return r_s, r_p


#: (cos, ambient index, medium index): metals, glass, TIR (glass to air), near index
#: matching, near grazing, a high-index absorber.
INTERFACES = [
    (c, n0, m)
    for c in (1.0, 0.7, 0.2, 1e-6)
    for n0, m in ((1.0, 0.197 + 3.09j), (1.0, 1.5), (1.5, 1.0 + 0j), (1.0, 1.0 + 1e-9),
                  (1.33, 3.4 + 2.7j), (1.0, 4.0 + 1e-6j))
]  # fmt: skip


def test_one_interface_matches_a_50_digit_reference():
    with jax.enable_x64(True):
        c = np.array([x[0] for x in INTERFACES])
        n = np.array([[x[1], x[2]] for x in INTERFACES], complex)
        amp = ff.stack_amplitudes(c, 500.0, n, np.zeros((len(c), 0)))
        worst = 0.0
        for j, (cj, n0, m) in enumerate(INTERFACES):
            r_s, r_p = _fresnel_mp(cj, n0, m)
            worst = max(worst, abs(complex(r_s) - complex(amp.r_s[j])))
            worst = max(worst, abs(complex(r_p) - complex(amp.r_p[j])))
        assert worst < 2e-15


@pytest.mark.parametrize("n0,m", [(1.0, 0.197 + 3.09j), (1.0, 1.5 + 0j), (1.5, 1.0 + 0j),
                                  (1.0, 3.4 + 2.7j), (1.33, 1.0 + 0j)])  # fmt: skip
def test_one_interface_equals_conductor_and_dielectric(n0, m):
    with jax.enable_x64(True):
        c = np.linspace(0.0, 1.0, POINTS)
        n = np.broadcast_to(np.array([n0, m], complex), (POINTS, 2))
        _, r, t, _, _ = _everything(c, np.full(POINTS, 500.0), n, np.zeros((POINTS, 0)))
        for j, pol in enumerate(("s", "p")):
            ref = ff.conductor(c, m.real, m.imag, n_i=n0, polarization=pol)
            np.testing.assert_allclose(r[j], np.asarray(ref), rtol=0, atol=5e-15)
            if m.imag == 0:
                ref = ff.dielectric(c, m.real, n_i=n0, polarization=pol)
                np.testing.assert_allclose(r[j], np.asarray(ref), rtol=0, atol=5e-15)
                np.testing.assert_allclose(t[j], 1 - np.asarray(ref), rtol=0, atol=5e-15)


# --- limits and edge cases -------------------------------------------------------------------
def test_a_zero_thickness_layer_is_no_layer():
    """A zero-thickness tungsten layer (padded with more zero-thickness layers) against one
    interface unpadded, to rounding; this is also what the table's padding relies on."""
    with jax.enable_x64(True):
        with_layer = Case("zero", (1.0, 3.4 + 2.7j, 1.5 + 0j), (0.0,))
        without = Case("none", (1.0, 1.5 + 0j), ())
        a, r_a, t_a, psi_a, _ = _evaluate(with_layer)
        b, r_b, t_b, psi_b, _ = _everything(*_unpadded(without))
        for x, y in [*zip(a, b, strict=True), (r_a, r_b), (t_a, t_b)]:
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=5e-15)
        np.testing.assert_allclose(np.asarray(psi_a), np.asarray(psi_b), rtol=0, atol=5e-14)


@pytest.mark.parametrize("case", [c for c in CASES if "tungsten" in c.name or "1 mm" in c.name],
                         ids=lambda c: c.name)  # fmt: skip
def test_thick_absorbers_reflect_as_their_top_interface(case):
    """1 um tungsten at 400 nm and 1 mm of k = 0.01: R is the top interface's R and T = 0 (tmm
    clamps the phase of such layers); gradients: the table's test."""
    with jax.enable_x64(True):
        _, r, t, _, _ = _evaluate(case)
        top = case.n[1]
        for j, pol in enumerate(("s", "p")):
            ref = ff.conductor(case.cos, top.real, top.imag, polarization=pol)
            np.testing.assert_allclose(r[j], np.asarray(ref), rtol=0, atol=1e-14)
            assert np.all(t[j] < 1e-30)


def test_grazing_incidence_reflects_everything():
    with jax.enable_x64(True):
        for case in CASES:
            c, wl, n, d = _arrays(case)
            _, r, t, _, _ = _everything(np.zeros_like(c), wl, n, d)
            assert np.all(np.asarray(r) == 1) and np.all(np.asarray(t) == 0), case.name


def test_total_internal_reflection_reflects_everything():
    """A lossless stack on a substrate of lower index than the ambient, beyond the critical
    angle: R = 1 to rounding, T = 0."""
    with jax.enable_x64(True):
        critical = np.degrees(np.arcsin(1 / 1.7))
        case = Case("tir", (1.7, 1.38, 2.1, 1.0), (80.0, 40.0),
                    theta_deg=np.linspace(critical + 1e-3, 90.0, POINTS))  # fmt: skip
        _, r, t, _, _ = _evaluate(case)
        assert np.all(np.abs(np.asarray(r) - 1) < 1e-14)
        assert np.all(np.asarray(t) == 0)


def test_the_normal_component_decays():
    """Im g >= 0 for absorbing and evanescent media, and the decaying root for a negative
    real g**2, signed zeros included."""
    with jax.enable_x64(True):
        c = jnp.array([0.0, 0.3, 1.0])[:, None]
        index = jnp.array([1.0, 0.2 + 3j, 1.5 + 1e-9j, 1.0, 1.2 - 0j, complex(1.0, -0.0)])
        parts = jax.jit(normal_parts)(c, jnp.full((3, 1), 1.5), index.real, index.imag)
        g = np.asarray(parts.re) + 1j * np.asarray(parts.im)
        assert np.all(np.asarray(parts.im) >= 0)
        # 1.0 under a 1.5 ambient at grazing: g = +i sqrt(1.25)
        np.testing.assert_allclose(complex(g[0, 3]), 1j * np.sqrt(1.25), rtol=1e-15)
        assert complex(g[0, 5]).imag > 0


def test_invalid_input_is_nan_and_bad_shapes_raise():
    with jax.enable_x64(True):
        for n, d in (((1.0 + 0.1j, 1.5), ()), ((1.0, 1.5 - 0.1j), ()), ((1.0, 1.4, 1.5), (-1.0,))):
            _, r, t, psi, _ = _evaluate(Case("invalid", n, d))
            assert np.all(np.isnan(r)) and np.all(np.isnan(t)) and np.all(np.isnan(psi))
        with pytest.raises(ValueError, match="L \\+ 2"):
            ff.stack_reflectance(0.5, 500.0, [1.0, 1.5], [10.0])
        with pytest.raises(ValueError, match="one boolean per layer"):
            ff.stack_reflectance(0.5, 500.0, [1.0, 1.4, 1.5], [10.0], incoherent=[True, False])
        with pytest.raises(ValueError, match="polarization"):
            ff.stack_reflectance(0.5, 500.0, [1.0, 1.5], [], polarization="x")


# --- gradients ---------------------------------------------------------------------------------
def _objective(c, wl, n_re, k, d):
    """What a fit might use, summed: R and T (both polarisations, from the recursion that
    stack_reflectance and stack_transmittance share), psi and Delta."""
    n = n_re + 1j * k
    r, t = _intensities(c, wl, n, d, None)
    psi, delta = ff.ellipsometry(c, wl, n, d)
    return jnp.sum(r[0] + 2 * r[1] + t[0] + 3 * t[1] + psi / 90 + jnp.cos(jnp.radians(delta)))


_gradient = jax.jit(jax.grad(_objective, argnums=(0, 2, 3, 4)))


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_gradients_are_finite_on_the_table_and_at_its_hard_points(case):
    with jax.enable_x64(True):
        c, wl, n, d = _arrays(case)
        layers = np.arange(n.shape[-1] - 2) < len(case.d)
        variants = [
            (n.real, n.imag, d),
            (n.real, n.imag, np.zeros_like(d)),  # zero thickness
            (n.real, np.zeros_like(n.imag), d),  # k = 0
            (np.broadcast_to(n.real[:, :1], n.shape), np.zeros_like(n.imag), d),  # all matched
            (np.where(np.r_[False, layers, False], 1.5, n.real), n.imag, d),  # layers of 1.5
        ]
        for n_re, k, dd in variants:
            for cos in (c, np.zeros_like(c), np.ones_like(c)):  # table, grazing, normal
                grads = _gradient(cos, wl, n_re.copy(), k.copy(), dd.copy())
                assert all(np.all(np.isfinite(np.asarray(g))) for g in grads), case.name


def test_gradients_are_finite_at_the_critical_angle_of_the_substrate():
    with jax.enable_x64(True):
        case = CASES[4]  # Kretschmann
        c, wl, n, d = _arrays(case)
        c = np.full(POINTS, np.sqrt(1 - (1 / 1.515) ** 2))
        grads = _gradient(c, wl, n.real.copy(), n.imag.copy(), d.copy())
        assert all(np.all(np.isfinite(np.asarray(g))) for g in grads)


def test_gradients_of_a_layer_matching_the_ambient_near_grazing():
    """A layer of the ambient's index (g = n_0 cos) at cos below sqrt(eps): the derivative
    in its index had been the rounding of 1 / cos terms (dDelta/dn = 81 by reverse mode,
    -116 forward, at cos(90 deg) = 6e-17; an 80-digit mpmath reference gives -2.5e-14),
    and it is of order cos. Above sqrt(eps) both modes agree with central differences."""
    with jax.enable_x64(True):

        def psi_delta(n, cos):
            index = jnp.array([1.0, n + 0j, 1.5 + 0j, 2.0 + 0.1j])
            d = jnp.array([80.0, 50.0])
            return jnp.stack(ff.ellipsometry(cos, 633.0, index, d))

        values = jax.jit(psi_delta)
        forward_of, reverse_of = jax.jit(jax.jacfwd(psi_delta)), jax.jit(jax.jacrev(psi_delta))
        for cos in (float(np.cos(np.radians(90.0))), 1e-14, 1e-10):
            forward, reverse = np.asarray(forward_of(1.0, cos)), np.asarray(reverse_of(1.0, cos))
            np.testing.assert_allclose(forward, reverse, rtol=1e-6, atol=1e-20)
            assert np.all(np.abs(forward) < 1e-6), (cos, forward)
        for cos in (1e-6, 1e-3):
            h = 1e-7
            numeric = (values(1.0 + h, cos) - values(1.0 - h, cos)) / (2 * h)
            forward = np.asarray(forward_of(1.0, cos))
            np.testing.assert_allclose(forward, np.asarray(numeric), rtol=2e-2, atol=1e-8)
            np.testing.assert_allclose(reverse_of(1.0, cos), forward, rtol=1e-3)


@pytest.mark.parametrize("case", [CASES[0], CASES[1], CASES[3], CASES[4], CASES[5]],
                         ids=lambda c: c.name)  # fmt: skip
def test_gradients_match_central_differences(case):
    with jax.enable_x64(True):
        c, wl, n, d = _arrays(case)
        c = 0.005 + 0.99 * c  # inside (0, 1), where the clamp leaves a central difference
        n_re, k = n.real.copy(), n.imag.copy()
        d = d.copy()
        grads = _gradient(c, wl, n_re, k, d)
        h = 1e-5

        def fd(which, j):
            """Fourth-order central difference of the objective in one input."""
            slot = {0: 0, 1: 2, 2: 3, 3: 4}[which]
            base = [c, wl, n_re, k, d]
            step = h * max(
                1.0, float(np.max(np.abs(base[slot] if j is None else base[slot][..., j])))
            )
            total = 0.0
            for weight, offset in ((8, 1), (-8, -1), (-1, 2), (1, -2)):
                args = [a.copy() for a in base]
                if j is None:
                    args[slot] = args[slot] + offset * step
                else:
                    args[slot][..., j] += offset * step
                total += weight * float(_objective(*args))
            return total / (12 * step)

        media = range(1, len(case.n))
        checks = [(1, case.position(j)) for j in media] + [(3, j) for j in range(len(case.d))]
        checks += [(2, case.position(j)) for j in media if case.n[j].imag]
        for which, j in checks:
            analytic = float(np.sum(np.asarray(grads[which])[..., j]))
            numeric = float(fd(which, j))
            assert abs(analytic - numeric) <= 1e-6 * max(1.0, abs(numeric)), (which, j)
        # the angle
        analytic = float(np.sum(np.asarray(grads[0])))
        numeric = float(fd(0, None))
        assert abs(analytic - numeric) <= 1e-5 * max(1.0, abs(numeric))


# --- float32 ---------------------------------------------------------------------------------
#: float32 against float64 on the table: R, T within 2e-5 (the Bragg mirror's 20 layers), psi
#: and Delta within 0.01 degrees.
F32_ATOL_RT = 2e-5
F32_ATOL_DEG = 1e-2


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_float32_is_finite_and_near_float64(case):
    with jax.enable_x64(True):
        _, r64, t64, psi64, delta64 = _evaluate(case)
        amp, r32, t32, psi32, delta32 = _evaluate(case, np.float32)
        assert amp.r_s.dtype == jnp.complex64 and r32[0].dtype == np.float32
        for a, b in ((r32, r64), (t32, t64)):
            for x, y in zip(a, b, strict=True):
                assert np.all(np.isfinite(x))
                np.testing.assert_allclose(x, y, rtol=0, atol=F32_ATOL_RT)
        np.testing.assert_allclose(np.asarray(psi32), np.asarray(psi64), atol=F32_ATOL_DEG)
        turn = np.degrees(np.angle(np.exp(1j * np.radians(np.asarray(delta32, float) - delta64))))
        np.testing.assert_allclose(turn, 0, atol=F32_ATOL_DEG)


@jax.jit
@functools.partial(jax.grad, argnums=(0, 2, 3, 4))
def _gradient_of_r(c, wl, n_re, k, d):
    return jnp.sum(ff.stack_reflectance(c, wl, n_re + 1j * k, d))


def test_float32_gradients_of_thick_absorbers_and_a_plasmon_are_finite():
    for case in [c for c in CASES if "tungsten" in c.name or "1 mm" in c.name or "gold," in c.name]:
        c, wl, n, d = _arrays(case, np.float32)
        for cos in (c, np.zeros_like(c), np.ones_like(c)):
            grads = _gradient_of_r(cos, wl, n.real.copy(), n.imag.copy(), d.copy())
            assert all(np.asarray(g).dtype == np.float32 for g in grads)
            assert all(np.all(np.isfinite(np.asarray(g))) for g in grads), case.name


# --- transformations and conventions -----------------------------------------------------------
def test_vmap_equals_broadcasting():
    with jax.enable_x64(True):
        case = CASES[1]
        _, r, _, _, _ = _evaluate(case)

        def one(c, wl, n, d):
            return ff.stack_reflectance(c, wl, n, d, polarization="s")

        mapped = jax.vmap(one)(*_arrays(case))
        np.testing.assert_allclose(np.asarray(mapped), r[0], rtol=0, atol=1e-15)


def test_delta_conventions():
    """Delta = 180 on bare glass below Brewster's angle, 0 above; negative on a metal, and
    pyElli's positive; tmm's half a turn away."""
    with jax.enable_x64(True):
        theta = np.linspace(0.0, 80.0, POINTS)
        _, _, _, _, delta = _evaluate(Case("glass", (1.0, 1.5 + 0j), (), theta_deg=theta))
        brewster = np.degrees(np.arctan(1.5))
        np.testing.assert_allclose(np.asarray(delta), np.where(theta < brewster, 180.0, 0.0),
                                   atol=1e-12)  # fmt: skip
        gold = Case("gold", (1.0, 0.197 + 3.09j), (), theta_deg=theta)
        _, _, _, psi, delta = _evaluate(gold)
        assert np.all((-180 < np.asarray(delta)[1:]) & (np.asarray(delta)[1:] < 0))
        _, d_elli = ff.stack.to_pyelli(psi, delta)
        assert np.all((0 < d_elli[1:]) & (d_elli[1:] < 180))
        _, d_360 = ff.stack.to_pyelli(psi, -np.asarray(delta), delta_range=(0, 360))
        assert np.all((180 < d_360[1:]) & (d_360[1:] < 360))
        _, back = ff.stack.from_pyelli(psi, d_elli)
        np.testing.assert_allclose(back[1:], np.asarray(delta)[1:])
        psi_t, delta_t = ff.stack.to_tmm(45.0, 180.0)
        assert (float(psi_t), float(delta_t)) == (np.pi / 4, 0.0)


# --- properties --------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    n=st.lists(st.floats(1.0, 4.0), min_size=6, max_size=6),
    k=st.lists(st.floats(0.0, 3.0), min_size=5, max_size=5),
    d=st.lists(st.floats(0.0, 2000.0), min_size=4, max_size=4),
    c=st.floats(0.0, 1.0),
    lossless=st.booleans(),
)
def test_energy_is_conserved(n, k, d, c, lossless):
    """R + T = 1 for lossless stacks (TIR included), A = 1 - R - T >= 0 and R <= 1 otherwise,
    at 16 angles from grazing to cos = c."""
    with jax.enable_x64(True):
        index = np.array(n, complex)
        if not lossless:
            index[1:] += 1j * np.array(k)
        case = Case("random", tuple(index), tuple(d),
                    theta_deg=np.degrees(np.arccos(np.linspace(0.0, c, POINTS))))  # fmt: skip
        _, r, t, _, _ = _evaluate(case)
        for rj, tj in zip(r, t, strict=True):
            assert np.all((0 <= rj) & (rj <= 1) & (0 <= tj) & (tj <= 1))
            if lossless:
                assert np.all(np.abs(rj + tj - 1) < 1e-12)
            else:
                assert np.all(1 - rj - tj >= -1e-12)


# --- descriptions by name and their TOML form ------------------------------------------------
STACK_TOML = """
ambient = "air"
substrate = "bk7"
[[layer]]
name = "oxide"
material = "SiO2"
thickness_nm = {start = 100, min = 0, max = 500, free = true}
[[layer]]
dispersion = "cauchy"
coefficients = {A = {start = 1.45, min = 1.3, max = 1.7}, B = 0.0036, C = 0}
thickness_nm = 50
[[layer]]
n = 2.0
k = {start = 0.01, min = 0, free = false}
thickness_nm = 1e6
incoherent = true
"""


def test_a_toml_stack_builds_the_arrays_by_name(tmp_path):
    with jax.enable_x64(True):
        path = tmp_path / "film.toml"
        path.write_text(STACK_TOML)
        stack = ff.Stack.from_toml(path)
        assert stack == ff.Stack.from_toml(STACK_TOML)
        assert list(stack.free) == ["oxide.thickness_nm", "layer2.A"]
        assert stack.free["oxide.thickness_nm"] == ff.stack.StackParameter(100.0, 0.0, 500.0)
        assert not stack.parameters["layer3.k"].free
        wl = np.array([450.0, 600.0])
        silica, glass = ff.materials.load("SiO2"), ff.materials.load("bk7")
        cauchy = ff.dispersion.Cauchy()(wl, {"A": 1.45, "B": 0.0036, "C": 0.0})
        n = np.stack([np.ones(2), np.interp(wl, silica.wavelength_nm, silica.n) + 0j, cauchy,
                      np.full(2, 2.0 + 0.01j),
                      np.interp(wl, glass.wavelength_nm, glass.n)
                      + 1j * np.interp(wl, glass.wavelength_nm, glass.k)], axis=-1)  # fmt: skip
        np.testing.assert_allclose(np.asarray(stack.indices(wl)), n, rtol=1e-15)
        direct = ff.stack_reflectance(0.9, wl, n, [100.0, 50.0, 1e6], incoherent=[0, 0, 1])
        np.testing.assert_allclose(np.asarray(stack.reflectance(0.9, wl)), np.asarray(direct))
        thicker = stack.reflectance(0.9, wl, values={"oxide.thickness_nm": 120.0})
        assert not np.allclose(np.asarray(thicker), np.asarray(direct))
        with pytest.raises(ValueError, match="coherent stack"):
            stack.ellipsometry(0.9, wl)


def test_a_coefficient_a_model_holds_by_default_may_be_left_out():
    """``cauchy:2`` holds C at 0: a layer may omit it, and is the three-term form with C = 0;
    the three-term form still needs its C."""
    text = (
        'ambient = 1\nsubstrate = 1.5\n[[layer]]\ndispersion = "{spec}"\n'
        "coefficients = {{A = {{start = 1.45, min = 1.3, max = 1.7}}, B = 0.0036}}\n"
        "thickness_nm = 50"
    )
    stack = ff.Stack.from_toml(text.format(spec="cauchy:2"))
    assert list(stack.free) == ["layer1.A"] and stack.parameters["layer1.C"] == 0.0
    wl = np.array([450.0, 600.0])
    with jax.enable_x64(True):
        three = ff.dispersion.Cauchy()(wl, {"A": 1.45, "B": 0.0036, "C": 0.0})
        np.testing.assert_array_equal(np.asarray(stack.indices(wl))[:, 1], np.asarray(three))
    with pytest.raises(ValueError, match=r"missing \['C'\]"):
        ff.Stack.from_toml(text.format(spec="cauchy"))


def test_an_open_bound_may_be_written_inf():
    stack = ff.Stack.from_toml(
        "ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\n"
        "thickness_nm = {start = 100, min = 0, max = inf}"
    )
    assert stack.free["layer1.thickness_nm"].max == np.inf


def test_a_stack_from_python_objects():
    with jax.enable_x64(True):
        film = ff.stack.Medium(dispersion=ff.dispersion.Cauchy(),
                               coefficients={"A": 1.45, "B": 0.0, "C": 0.0})  # fmt: skip
        stack = ff.Stack(1.0, [ff.Layer(film, 80.0), ff.Layer("gold", 30.0)], 1.5 + 0j)
        wl = 600.0
        gold = ff.materials.load("gold").at(wl)
        n = [1.0, 1.45, gold[0] + 1j * gold[1], 1.5]
        psi, delta = stack.ellipsometry(0.6, wl)
        ref = ff.ellipsometry(0.6, wl, n, [80.0, 30.0])
        np.testing.assert_allclose([float(psi), float(delta)], [float(x) for x in ref], rtol=1e-12)


@pytest.mark.parametrize(
    "text,message",
    [
        ('ambient = "air"', "<text>: substrate: missing; add substrate"),
        ('ambient = 1\nsubstrate = "unobtainium"', "substrate: unknown material 'unobtainium'"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4", "layer\\[0\\]: no thickness_nm; add"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nthickness_nm = {start = -1, min = 0}",
         "layer\\[0\\].thickness_nm: start -1 is outside"),
        ('ambient = 1\nsubstrate = 1.5\n[[layer]]\nmaterial = "gold"\nn = 3\nthickness_nm = 3',
         "exactly one"),
        ('ambient = 1\nsubstrate = 1.5\n[[layer]]\ndispersion = "cauchy"\n'
         "coefficients = {A = 1}\nthickness_nm = 3", "coefficients: the cauchy model takes"),
        ('ambient = 1\nsubstrate = 1.5\n[[layer]]\nmaterial = "gold"\nthickness = 3',
         "layer\\[0\\].thickness: unknown key; use"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nthickness_nm = {start = 1, fre = 1}",
         "unknown key 'fre'"),
        ("ambient = [", "<text>: not TOML"),
        # TOML reads nan, inf and 1e400 (inf) as numbers: they had passed, to a fit's raw
        # OverflowError or an evaluation's message naming no key
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nthickness_nm = nan",
         "layer\\[0\\].thickness_nm: nan is not a finite number"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nthickness_nm = 1e400",
         "layer\\[0\\].thickness_nm: inf is not a finite number"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = inf\nthickness_nm = 10",
         "layer\\[0\\].n: inf is not a finite number"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\nk = -inf\nthickness_nm = 10",
         "layer\\[0\\].k: -inf is not a finite number"),
        ("ambient = 1\nsubstrate = inf", "substrate: inf is not a finite number"),
        ('ambient = 1\nsubstrate = 1.5\n[[layer]]\nname = "substrate"\nn = 1.4\n'
         "thickness_nm = 10", "layer name 'substrate' is reserved"),
        ("ambient = 1\nsubstrate = 1.5\n[[layer]]\nn = 1.4\n"
         "thickness_nm = {start = nan, min = 0, max = 10}",
         "thickness_nm.start: nan is not a finite number"),
    ],
)  # fmt: skip
def test_bad_toml_is_one_line_naming_the_key_and_the_fix(text, message):
    with pytest.raises(ValueError, match=message) as error:
        ff.Stack.from_toml(text)
    assert "\n" not in str(error.value) and "; " in str(error.value)


def test_a_missing_toml_file_is_named(tmp_path):
    with pytest.raises(ValueError, match=r"missing\.toml: cannot read"):
        ff.Stack.from_toml(tmp_path / "missing.toml")


def test_stack_intensities_equal_the_four_calls() -> None:
    """One evaluation's R_s, R_p, T_s and T_p are those of stack_reflectance and
    stack_transmittance per polarisation, to the last bit (the same recursion)."""
    cos = np.cos(np.radians(np.linspace(0.0, 89.0, 12)))[:, None]
    wavelength = np.linspace(400.0, 700.0, 5)
    n = np.array([1.0, 2.1 + 0.01j, 1.46, 1.52])
    d = np.array([80.0, 120.0])
    out = ff.stack_intensities(cos, wavelength, n, d)
    for pol in ("s", "p"):
        r = ff.stack_reflectance(cos, wavelength, n, d, polarization=pol)
        t = ff.stack_transmittance(cos, wavelength, n, d, polarization=pol)
        np.testing.assert_array_equal(getattr(out, f"R_{pol}"), r)
        np.testing.assert_array_equal(getattr(out, f"T_{pol}"), t)


def test_psi_and_delta_of_a_stack_without_an_interface_are_nan():
    """One index throughout reflects nothing: rho = 0/0 has no value (its limit depends on
    the path), where rounding had given any psi (45, 0 or 90 degrees)."""
    with jax.enable_x64(True):
        c = np.array([1.0, 0.5, 0.2])
        for index in (1.0, 1.5, 2.0 + 0.1j):
            psi, delta = ff.ellipsometry(c, 633.0, np.full(3, index), np.array([100.0]))
            assert np.all(np.isnan(psi)) and np.all(np.isnan(delta))
        psi, delta = ff.ellipsometry(c, 633.0, np.array([1.5, 1.5, 1.5 + 1e-9]), np.array([100.0]))
        assert np.all(np.isfinite(psi)) and np.all(np.isfinite(delta))


def test_a_library_liquid_is_an_ambient():
    """Water's tabulated k (2e-9 at 550 nm, metres of absorption length) is taken as 0 in
    an ambient, which must be transparent, rather than the stack refused."""
    from fresnel_fit.stack import Layer, Stack

    with jax.enable_x64(True):
        water = ff.materials.load("water")
        n = float(np.interp(550.0, water.wavelength_nm, water.n))
        assert 0 < float(np.interp(550.0, water.wavelength_nm, water.k)) < 1e-6
        cos = np.array([1.0, 0.8, 0.3])
        immersed = Stack("water", [Layer(1.38, 100.0)], "bk7").reflectance(cos, 550.0)
        plain = Stack(n, [Layer(1.38, 100.0)], "bk7").reflectance(cos, 550.0)
        np.testing.assert_allclose(immersed, plain, rtol=1e-14)
