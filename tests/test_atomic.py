"""Atomic writes under interruption: the whole file or the old one, and the interrupt itself
reaches the caller (a resumable run exits 130 on Ctrl-C, test_experiments_run.py)."""

import os

import pytest

from spcoa_jax import atomic


def _interrupt(after_rename: bool):
    real = os.replace

    def replace(src, dst):
        if after_rename:
            real(src, dst)
        raise KeyboardInterrupt

    return replace


@pytest.mark.parametrize("after_rename", [False, True])
def test_an_interrupt_leaves_a_whole_file_and_no_temporary(tmp_path, monkeypatch, after_rename):
    path = tmp_path / "r.json"
    path.write_bytes(b"old")
    monkeypatch.setattr(atomic.os, "replace", _interrupt(after_rename))
    with pytest.raises(KeyboardInterrupt):
        atomic.write_atomic(path, b"new")
    assert path.read_bytes() == (b"new" if after_rename else b"old")
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]
