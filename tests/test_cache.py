"""The persistent compilation cache (spcoa_jax/cache.py): where it goes, how it is turned off,
and that ``spcoa --help`` still imports no jax to set it up."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest

from spcoa_jax.cache import CACHE_ENV, cache_folder, enable_compilation_cache
from spcoa_jax.cli import main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def restore_cache():
    """Put the test run's cache (conftest.py's) back after a test has moved it."""
    before = jax.config.jax_compilation_cache_dir
    yield
    if before is None:
        jax.config.update("jax_compilation_cache_dir", None)
        from jax.experimental.compilation_cache import compilation_cache
        compilation_cache.reset_cache()
    else:
        enable_compilation_cache(before)


def test_the_folder_given_is_set_and_every_program_is_cached(tmp_path, restore_cache):
    folder = tmp_path / "a" / "jax"
    assert enable_compilation_cache(folder) == folder and folder.is_dir()
    assert jax.config.jax_compilation_cache_dir == str(folder)
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0
    assert jax.config.jax_persistent_cache_min_entry_size_bytes == -1
    # a program compiled from now on lands in the folder (on CPU too), however small
    jax.jit(lambda x: x * 3.0 + 0.25)(jnp.arange(7.0)).block_until_ready()
    assert any(p.name.endswith("-cache") for p in folder.iterdir())


def test_the_environment_names_the_folder_or_turns_it_off(tmp_path, monkeypatch, restore_cache):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "env"))
    assert cache_folder() == tmp_path / "env"
    assert enable_compilation_cache() == tmp_path / "env"
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "env")
    for off in ("off", "OFF", " off "):
        monkeypatch.setenv(CACHE_ENV, off)
        assert cache_folder() is None and enable_compilation_cache() is None
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "env")  # left as it was
    # an explicit folder wins over the environment
    assert enable_compilation_cache(tmp_path / "given") == tmp_path / "given"


def test_the_default_folder_is_the_user_cache(tmp_path, monkeypatch):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_folder() == tmp_path / "spcoa-jax" / "jax"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_folder() == tmp_path / "home" / ".cache" / "spcoa-jax" / "jax"


def test_an_unwritable_folder_warns_and_leaves_the_cache_alone(tmp_path, restore_cache):
    blocker = tmp_path / "file"
    blocker.write_text("")
    before = jax.config.jax_compilation_cache_dir
    with pytest.warns(UserWarning, match="no JAX compilation cache"):
        assert enable_compilation_cache(blocker / "jax") is None
    assert jax.config.jax_compilation_cache_dir == before


def test_the_command_turns_it_on_unless_told_not_to(tmp_path, monkeypatch, restore_cache):
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cli"))
    with pytest.raises(SystemExit):  # a bare `spcoa bench` is a usage error, after the set-up
        main(["bench"])
    assert not (tmp_path / "cli").exists()  # argparse fails before the cache is touched
    monkeypatch.setattr("spcoa_jax.cli.bench.main", lambda args: 0)
    assert main(["--no-cache", "bench", "mcl"]) == 0
    assert not (tmp_path / "cli").exists()
    assert main(["bench", "mcl"]) == 0
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "cli")


def test_help_imports_no_jax():
    code = ("import sys; from spcoa_jax.cli import main\n"
            "try: main(['--help'])\nexcept SystemExit: pass\n"
            "try: main(['--no-cache', '--help'])\nexcept SystemExit: pass\n"
            "print('jax' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "False"
    assert "--no-cache" in done.stdout
