"""Save and load a learned Θ: ``theta.npz`` (arrays) and ``theta.json`` (vocabulary, hyper),
each written to a temporary file first and renamed, so a reader never sees half a result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spcoa_jax.atomic import save_npz_atomic, write_atomic
from spcoa_jax.concepts.hyper import Hyper, Theta
from spcoa_jax.errors import SpcoaError

OPTIONAL = ("log_W0", "log_lambda")


def save_theta(folder, theta: Theta, vocab, hyper: Hyper, extra: dict | None = None) -> None:
    """Write Θ with its vocabulary (one word per column of W) and hyper-parameters."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {k: np.asarray(v) for k, v in theta._asdict().items() if v is not None}
    save_npz_atomic(folder / "theta.npz", **arrays)
    meta = {"vocab": list(vocab), "hyper": hyper._asdict(), **(extra or {})}
    write_atomic(folder / "theta.json", json.dumps(meta, ensure_ascii=False).encode())


def load_theta(folder):
    """(Θ, vocab, hyper, meta) from a folder written by :func:`save_theta`."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / "theta.json").read_text(encoding="utf-8"))
        with np.load(folder / "theta.npz") as z:
            # the background-switch fields are there only for a Θ of that word model
            theta = Theta(**{k: np.asarray(z[k]) for k in Theta._fields
                             if k in z.files or k not in OPTIONAL})
    except (OSError, ValueError, KeyError) as err:
        raise SpcoaError(f"expected theta.npz and theta.json from 'spcoa learn --out' ({err})",
                         path=folder) from err
    h = meta.get("hyper", {})
    hyper = Hyper(**{k: (tuple(map(tuple, v)) if k == "V0" else tuple(v) if k == "m0" else v)
                     for k, v in h.items()})
    if theta.log_W.shape[1] != len(meta.get("vocab", [])):
        raise SpcoaError(f"expected {theta.log_W.shape[1]} words in 'vocab'",
                         path=folder / "theta.json", key="vocab")
    return theta, tuple(meta["vocab"]), hyper, meta
