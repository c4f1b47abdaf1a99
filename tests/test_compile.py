"""The library's compile options: chosen at the first call, only for top-level programs,
and without effect on the values."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fresnel_fit as ff
from fresnel_fit import _compile

DATA = Path(__file__).resolve().parents[1] / "data" / "synthetic"


def test_cpu_programs_get_the_vector_width_and_the_environment_can_set_it(monkeypatch):
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    monkeypatch.delenv(_compile.VECTOR_WIDTH_VARIABLE, raising=False)
    assert _compile.options() == {"xla_cpu_prefer_vector_width": 512}
    monkeypatch.setenv(_compile.VECTOR_WIDTH_VARIABLE, "256")
    assert _compile.options({"x": 1}) == {"xla_cpu_prefer_vector_width": 256, "x": 1}
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert _compile.options({"x": 1}) == {}  # other backends: XLA's defaults


@pytest.mark.parametrize("value", ["1024", "wide", ""])
def test_a_bad_vector_width_names_the_variable_and_the_choices(monkeypatch, value):
    monkeypatch.setattr(jax, "default_backend", lambda: "cpu")
    monkeypatch.setenv(_compile.VECTOR_WIDTH_VARIABLE, value)
    with pytest.raises(ValueError, match=f"{_compile.VECTOR_WIDTH_VARIABLE}=.*128, 256, 512"):
        _compile.options()


def test_a_library_function_runs_under_every_transformation():
    """Options are taken only by top-level programs: under jit, grad and vmap the function is
    jitted plainly, and every way of calling it gives the same values."""
    cos = jnp.linspace(0.0, 1.0, 33)
    top = ff.conductor(cos, 0.4, 2.4)
    plain = jax.jit(ff.conductor.__wrapped__, static_argnames="polarization")(cos, 0.4, 2.4)
    np.testing.assert_allclose(top, plain, rtol=1e-12, atol=0)
    np.testing.assert_allclose(jax.jit(ff.conductor)(cos, 0.4, 2.4), top, rtol=1e-12)
    np.testing.assert_allclose(jax.vmap(ff.conductor, (0, None, None))(cos, 0.4, 2.4), top)
    grad = jax.grad(lambda n: ff.conductor(cos, n, 2.4).sum())(0.4)
    step = 1e-6
    numeric = (ff.conductor(cos, 0.4 + step, 2.4) - ff.conductor(cos, 0.4 - step, 2.4)).sum()
    np.testing.assert_allclose(grad, numeric / (2 * step), rtol=1e-5)


def test_the_first_call_compiles_and_the_signature_is_the_functions():
    calls = []

    @_compile.jit(static_argnames="power")
    def raised(x: jax.Array, *, power: int = 2) -> jax.Array:
        """x to a power."""
        calls.append(power)
        return x**power

    assert raised.__doc__ == "x to a power." and raised.__name__ == "raised"
    assert not calls  # nothing traced at definition
    np.testing.assert_allclose(raised(jnp.arange(3.0), power=3), [0.0, 1.0, 8.0])
    raised(jnp.arange(3.0), power=3)
    assert calls == [3]  # traced once, then the compiled program
    compiled = raised.lower(jnp.arange(3.0)).compile()  # the top-level program, ahead of time
    np.testing.assert_allclose(compiled(jnp.arange(3.0)), [0.0, 1.0, 4.0])


def test_the_command_refuses_a_bad_vector_width_in_one_line(monkeypatch, capsys, tmp_path):
    from fresnel_fit.cli import main

    monkeypatch.setenv(_compile.VECTOR_WIDTH_VARIABLE, "wide")
    monkeypatch.setenv("FRESNEL_FIT_CACHE_DIR", "")
    out = tmp_path / "fits.csv"
    status = main(["fit", str(DATA / "glass_noisy.csv"), "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 2 and not out.exists() and captured.out == ""
    assert captured.err.count("\n") == 1
    assert f"{_compile.VECTOR_WIDTH_VARIABLE}='wide'" in captured.err and "512" in captured.err


@pytest.mark.parametrize(("variable", "kept"), [(None, 0.5), ("2.5", 0.0)])
def test_the_command_keeps_programs_of_half_a_second_unless_jax_is_told_otherwise(
    monkeypatch, tmp_path, variable, kept
):
    """The command's cache threshold is 0.5 s; where JAX's own variable is set, JAX has read
    it and the command leaves it (here the tests' 0.0 stands for what JAX read)."""
    from fresnel_fit.cli import _enable_compilation_cache

    name = "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"
    setting = "jax_persistent_cache_min_compile_time_secs"
    before = getattr(jax.config, setting)
    folder = jax.config.jax_compilation_cache_dir or str(tmp_path)  # the run's: left as it is
    monkeypatch.setenv("FRESNEL_FIT_CACHE_DIR", folder)
    if variable is None:
        monkeypatch.delenv(name, raising=False)
    else:
        monkeypatch.setenv(name, variable)
    jax.config.update(setting, 0.0)
    try:
        _enable_compilation_cache()
        assert getattr(jax.config, setting) == kept
        assert jax.config.jax_compilation_cache_dir == folder
    finally:
        jax.config.update(setting, before)
