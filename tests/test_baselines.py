"""k-means on positions: exact on separated blobs, best of its starts, BIC's k on isotropic
blobs, and one key's labels whatever other k are asked beside it."""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spcoa_jax.cli import main
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.baselines import K_MAX, kmeans, kmeans_bic, kmeans_report, plusplus
from spcoa_jax.metrics import ari

CENTRES = np.array([[0.0, 0.0], [8.0, 0.0], [0.0, 8.0], [8.0, 8.0]])


def _blobs(seed=0, per=15, sd=0.5):
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(len(CENTRES)), per)
    return (CENTRES[y] + rng.normal(0.0, sd, (len(y), 2))).astype(np.float32), y


def test_recovers_separated_blobs():
    x, y = _blobs()
    fit = kmeans(jax.random.key(0), x, 4)
    assert float(ari(fit.labels, jnp.asarray(y), K_MAX, 4)) == pytest.approx(1.0)
    assert set(np.asarray(fit.labels).tolist()) == {0, 1, 2, 3}


def test_keeps_the_start_of_lowest_inertia():
    x = np.random.default_rng(1).uniform(0.0, 10.0, (60, 2)).astype(np.float32)
    fit = kmeans(jax.random.key(2), x, 7)
    inertias = np.asarray(fit.inertias)
    assert inertias.shape == (20,) and inertias.max() > inertias.min()  # the starts differ
    assert float(fit.inertia) <= inertias.min()
    labels, mu = np.asarray(fit.labels), np.asarray(fit.mu)
    assert float(fit.inertia) == pytest.approx(float(((x - mu[labels]) ** 2).sum()), rel=1e-5)


def test_bic_picks_the_true_k():
    for seed in range(2):
        x, y = _blobs(seed)
        chosen = kmeans_bic(jax.random.key(seed), x)
        assert int(chosen.k) == 4
        assert float(ari(chosen.labels, jnp.asarray(y), K_MAX, 4)) == pytest.approx(1.0)


def test_one_key_gives_one_answer_whatever_else_is_asked():
    x = np.random.default_rng(3).uniform(0.0, 10.0, (60, 2)).astype(np.float32)
    key = jax.random.key(4)
    alone = np.asarray(kmeans(key, x, 4).labels)
    batched = jax.vmap(lambda k: kmeans(key, x, k).labels)(jnp.array([2, 4, 9]))
    np.testing.assert_array_equal(np.asarray(batched[1]), alone)
    chosen = kmeans_bic(key, x)
    np.testing.assert_array_equal(np.asarray(chosen.labels),
                                  np.asarray(kmeans(key, x, int(chosen.k)).labels))
    seeding = jax.jit(plusplus)
    np.testing.assert_array_equal(np.asarray(seeding(key, x, 3))[:3],
                                  np.asarray(seeding(key, x, 8))[:3])


def test_report_and_its_errors():
    x, y = _blobs()
    report = kmeans_report(lambda seed: SimpleNamespace(x=x, labels=y), 2)
    assert report["k_true"]["k"] == 4 and report["k_true"]["ARI_C"]["n"] == 2
    assert report["k_true"]["ARI_C"]["mean"] == pytest.approx(1.0)
    assert set(report["k_bic"]) == {"k", "ARI_C"}
    with pytest.raises(SpcoaError, match="ground-truth labels"):
        kmeans_report(lambda seed: SimpleNamespace(x=x, labels=None), 1)
    with pytest.raises(SpcoaError, match="1 ≤ k ≤"):
        kmeans(jax.random.key(0), x, K_MAX + 1)


def test_learn_refuses_the_baseline_without_labels(tmp_path, capsys):
    (tmp_path / "p.txt").write_text("0.0 0.0\n0.3 0.1\n5.0 4.0\n5.2 4.1\n")
    (tmp_path / "s.txt").write_text("ここ だいどころ\nだいどころ\nげんかん\nここ げんかん\n")
    assert main(["learn", "--positions", str(tmp_path / "p.txt"), "--sentences",
                 str(tmp_path / "s.txt"), "--baseline", "kmeans", "--json"]) == 2
    assert "--baseline kmeans is scored against the ground-truth labels" in capsys.readouterr().err
