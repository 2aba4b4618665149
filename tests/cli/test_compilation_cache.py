"""The CLI's compilation cache: where MMAUV_CACHE_DIR says, and none (jax.config untouched) when it
is off, as in the rest of the suite (tests/conftest.py)."""
import jax

from mmauv_jax.cli.main import enable_compilation_cache


def test_cache_goes_to_mmauv_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("MMAUV_CACHE_DIR", str(tmp_path))
    assert enable_compilation_cache() == str(tmp_path)
    assert jax.config.jax_compilation_cache_dir == str(tmp_path)  # restored by the conftest fixture


def test_cache_off_leaves_jax_config_alone():
    before = dict(jax.config.values)
    assert enable_compilation_cache() is None
    assert dict(jax.config.values) == before
