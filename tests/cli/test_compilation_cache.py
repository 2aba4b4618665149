"""The CLI's compilation cache: where MMAUV_CACHE_DIR says, none (jax.config untouched) when it
is off, and an explicit JAX_COMPILATION_CACHE_DIR (as the test run's own cache, tests/conftest.py)
left as it is."""
import jax

from mmauv_jax.cli.main import enable_compilation_cache


def test_cache_goes_to_mmauv_cache_dir(monkeypatch, tmp_path):
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("MMAUV_CACHE_DIR", str(tmp_path))
    assert enable_compilation_cache() == str(tmp_path)
    assert jax.config.jax_compilation_cache_dir == str(tmp_path)  # restored by the conftest fixture


def test_cache_off_leaves_jax_config_alone(monkeypatch):
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    before = dict(jax.config.values)
    assert enable_compilation_cache() is None
    assert dict(jax.config.values) == before


def test_an_explicit_jax_cache_dir_is_left_as_set(monkeypatch, tmp_path):
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "theirs"))
    monkeypatch.setenv("MMAUV_CACHE_DIR", str(tmp_path / "ours"))
    before = dict(jax.config.values)
    assert enable_compilation_cache() == str(tmp_path / "theirs")
    assert dict(jax.config.values) == before
