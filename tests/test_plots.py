"""The figures render from a small result folder built by hand after the runner's contract, draw
what the folder holds (checked on the returned Figures), and name any missing file."""

from __future__ import annotations

import json
import shutil

import matplotlib.image
import numpy as np
import pytest
from matplotlib.patches import Ellipse, Rectangle

from spcoa_jax import cli, plots
from spcoa_jax.concepts.hyper import Hyper, Theta
from spcoa_jax.concepts.store import save_theta
from spcoa_jax.errors import SpcoaError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
L, K = 4, 5
VOCAB = ("だいどころ", "げんかん", "koko", "desu", "wa", "terebimae")
CENTRES = np.array([[1.0, 1.0], [3.0, 1.0], [2.0, 3.0]])
SUMMARY = {
    "lattice/spcoa": {"ARI_C": {"mean": 0.8, "std": 0.1, "n": 2},
                      "ARI_i": {"mean": 0.7, "std": 0.05, "n": 2},
                      "PAR_name": {"mean": 0.82, "std": 0.02, "n": 2},
                      "loc_error_m": {"mean": 0.3, "std": 0.1, "n": 2}},
    "bos/spcoa": {"ARI_C": {"mean": 0.4, "std": 0.2, "n": 2},
                  "ARI_i": {"mean": 0.5, "std": 0.1, "n": 2},
                  "PAR_name": {"mean": 0.67, "std": 0.05, "n": 2}},
    "lattice/dpm": {"ARI_C": {"mean": 0.3, "std": 0.1, "n": 2},
                    "ARI_i": {"mean": 0.2, "std": 0.1, "n": 2}},
    "mcl_baseline": {"loc_error_m": {"mean": 1.5, "std": 0.4, "n": 2},
                     "EAR": {"mean": 0.4, "std": 0.1, "n": 2}},
}
LOC = {  # (trial, condition) -> (loc_error_m, EAR)
    (0, "mcl_baseline"): (1.9, 0.3), (0, "lattice/spcoa"): (0.2, 0.9), (0, "bos/spcoa"): (0.6, 0.7),
    (1, "mcl_baseline"): (1.1, 0.5), (1, "lattice/spcoa"): (0.4, 0.8), (1, "bos/spcoa"): (0.9, 0.6)}


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")


def _theta(rng) -> Theta:
    """Θ with concepts 0, 2, 3 used, and position distributions 0, 1, 3 at the three centres."""
    log_W = np.log(rng.dirichlet(np.full(len(VOCAB), 0.5), size=L)).astype(np.float32)
    mu = rng.uniform(0.5, 3.5, size=(K, 2)).astype(np.float32)
    mu[[0, 1, 3]] = CENTRES
    Sigma = np.tile(np.diag([0.04, 0.01]).astype(np.float32), (K, 1, 1))
    Sigma[1] = [[0.05, 0.03], [0.03, 0.04]]  # tilted, to pin the ellipse's orientation
    log_phi = np.log(rng.dirichlet(np.full(K, 0.3), size=L)).astype(np.float32)
    log_pi = np.log(np.full(L, 1.0 / L, np.float32))
    return Theta(log_W, mu, Sigma, log_phi, log_pi)


def make_run(root, rng=None):
    """A two-trial result folder after the runner's contract, with tiny arrays."""
    rng = rng or np.random.default_rng(0)
    art = root / "artifacts"
    art.mkdir(parents=True)
    occ = np.zeros((45, 45), np.float32)  # 0.1 m cells, walls around a 4 m x 4 m room
    occ[:3], occ[-3:], occ[:, :3], occ[:, -3:] = 1.0, 1.0, 1.0, 1.0
    occ[20:25, 10:30] = 0.5
    np.savez(art / "map.npz", occupancy=occ, resolution=np.float32(0.1),
             origin=np.array([-0.25, -0.25, 0.0], np.float32))
    _write(root / "config.json", json.dumps({"world": "test"}))
    labels = np.repeat([0, 1, 2], 4)
    x = CENTRES[labels] + rng.normal(0, 0.1, (12, 2))
    rows = []
    for trial in (0, 1):
        tdir = art / f"trial{trial:03d}"
        tdir.mkdir()
        np.savez(tdir / "teaching.npz", x=x.astype(np.float32), labels=labels, places=labels)
        for cond in ("lattice_spcoa", "bos_spcoa"):
            save_theta(tdir / cond, _theta(rng), VOCAB, Hyper(L=L, K=K))
            np.savez(tdir / cond / "assign.npz", C=np.array([0, 2, 3])[labels],
                     i=np.array([0, 1, 3])[labels])
        T = 30
        errors = {f"errors_{n}": np.linspace(e0, 0.1, T).astype(np.float32)
                  for n, e0 in (("mcl_baseline", 2.0), ("lattice_spcoa", 1.0), ("bos_spcoa", 1.5))}
        np.savez(tdir / "localization.npz", x_true=np.zeros((T, 3), np.float32),
                 utter_steps=np.array([10, 20]), **errors)
        for cond in ("lattice_spcoa", "bos_spcoa"):
            M = 50
            before = np.column_stack([rng.uniform(0, 4, (M, 2)), rng.uniform(-np.pi, np.pi, M)])
            after = np.column_stack([CENTRES[0] + rng.normal(0, 0.1, (M, 2)), np.zeros(M)])
            np.savez(tdir / f"particles_{cond}.npz", before=before, after=after,
                     # float32, as the runner saves them (float32 alpha once rounded above 1)
                     before_w=np.full(M, -np.log(M), np.float32),
                     after_w=rng.normal(size=M).astype(np.float32),
                     x_true=np.array([1.0, 1.0, 0.0]), step=np.int32(10))
        for cond in ("lattice/spcoa", "bos/spcoa", "lattice/dpm"):
            rows.append({"trial": trial, "condition": cond, "ARI_C": 0.5, "ARI_i": 0.5})
        for (t, cond), (err, ear) in LOC.items():
            if t == trial:
                rows.append({"trial": t, "condition": cond, "loc_error_m": err, "EAR": ear})
    _write(root / "results.jsonl", "".join(json.dumps(r) + "\n" for r in rows))
    _write(root / "summary.json", json.dumps(SUMMARY))
    return root


@pytest.fixture
def run(tmp_path):
    return make_run(tmp_path / "run")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = make_run(tmp_path_factory.mktemp("rendered") / "run")
    return root, plots.render(root)


def _bars(ax):
    return [p for p in ax.patches if isinstance(p, Rectangle)]


def test_every_figure_is_a_png_with_content(rendered):
    root, (written, skipped) = rendered
    assert skipped == {}
    assert set(written) == set(plots.FIGURES)
    for name, path in written.items():
        assert path == root / "figures" / f"{name}.png"
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        img = matplotlib.image.imread(path)
        assert img.shape[0] > 300 and img.shape[1] > 300
        rgb = np.round(img[..., :3] * 255).astype(np.uint32)
        colours = np.unique((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2])
        assert colours.size > 50, f"{name} is nearly blank"
        assert (rgb.sum(-1) < 600).mean() > 0.01, f"{name} has almost nothing drawn on it"
        assert not list(path.parent.glob("*.tmp"))


def test_fig4_draws_a_two_sigma_ellipse_per_used_position_distribution(run):
    fig = plots.fig4_concepts(plots.ResultFolder(run))
    ax = fig.axes[0]
    ellipses = [p for p in ax.patches if isinstance(p, Ellipse)]
    assert sorted(t.get_text() for t in ax.texts) == ["0", "1", "3"]
    assert len(ellipses) == 3
    theta = np.load(run / "artifacts/trial000/lattice_spcoa/theta.npz")
    for e, k in zip(ellipses, (0, 1, 3)):
        mu, Sigma = theta["mu"][k].astype(float), theta["Sigma"][k].astype(float)
        angle = np.linspace(0.0, 2 * np.pi, 17)  # the patch maps the unit circle onto its contour
        circle = np.column_stack([np.cos(angle), np.sin(angle)])
        boundary = e.get_patch_transform().transform(circle)
        d = boundary - mu
        mahalanobis2 = np.einsum("nd,de,ne->n", d, np.linalg.inv(Sigma), d)
        np.testing.assert_allclose(mahalanobis2, 4.0, rtol=1e-4)
    # the teaching positions, one scatter per label, at the positions of teaching.npz
    teach = np.load(run / "artifacts/trial000/teaching.npz")
    drawn = np.concatenate([c.get_offsets() for c in ax.collections])
    np.testing.assert_allclose(np.sort(drawn, 0), np.sort(teach["x"], 0), rtol=1e-6)


def test_fig5_shows_W_and_phi_of_the_used_concepts_with_romaji_labels(run):
    fig = plots.fig5_words(plots.ResultFolder(run), top=2)
    ax_w, ax_phi = fig.axes[:2]
    theta = np.load(run / "artifacts/trial000/lattice_spcoa/theta.npz")
    W = np.exp(theta["log_W"].astype(float))[[0, 2, 3]]
    words = []
    for row in W:
        words += [v for v in np.argsort(-row, kind="stable")[:2] if v not in words]
    np.testing.assert_allclose(ax_w.images[0].get_array(), W[:, words], rtol=1e-5)
    labels = [t.get_text() for t in ax_w.get_xticklabels()]
    assert labels == [plots.display_word(VOCAB[v]) for v in words]
    assert [t.get_text() for t in ax_w.get_yticklabels()] == ["C=0", "C=2", "C=3"]
    phi = np.exp(theta["log_phi"].astype(float))[[0, 2, 3]][:, [0, 1, 3]]
    np.testing.assert_allclose(ax_phi.images[0].get_array(), phi, rtol=1e-5)
    assert [t.get_text() for t in ax_phi.get_xticklabels()] == ["0", "1", "3"]
    # the mass not shown, on the right of each row
    rest_w, rest_phi = fig.axes[2:4]
    for rest, shown in ((rest_w, W[:, words]), (rest_phi, phi)):
        expected = [f"{1 - r:.2f}" for r in shown.sum(1)]
        assert [t.get_text() for t in rest.get_yticklabels()] == expected


def test_display_word_turns_kana_into_the_papers_romaji():
    assert plots.display_word("だいどころ") == "daidokoro"
    assert plots.display_word("キッチン") == "kiqchiN"
    assert plots.display_word("geNkaN") == "geNkaN"
    assert plots.display_word("台所") == "台所"  # no kana: shown as it is


def test_fig6_bars_are_the_summary_means_with_std_in_paper_order(run):
    ax = plots.fig6_ari(plots.ResultFolder(run)).axes[0]
    order = ["lattice/spcoa", "bos/spcoa", "lattice/dpm"]
    heights = [b.get_height() for b in _bars(ax)]
    # the words-only DPM has no position distributions: no ARI_i bar
    expected = ([SUMMARY[c]["ARI_C"]["mean"] for c in order]
                + [SUMMARY[c]["ARI_i"]["mean"] for c in order[:2]])
    np.testing.assert_allclose(heights, expected)
    centres = [b.get_x() + b.get_width() / 2 for b in _bars(ax)]
    np.testing.assert_allclose(centres, [-0.2, 0.8, 2.0, 0.2, 1.2])
    assert [t.get_text() for t in ax.get_xticklabels()] == [
        "SpCoA (latticelm)", "SpCoA (BoS)", "DPM (latticelm)"]
    caps = [c for c in ax.containers if hasattr(c, "lines")]
    segs = caps[0].lines[2][0].get_segments()
    np.testing.assert_allclose([s[1, 1] - s[0, 1] for s in segs],
                               [2 * SUMMARY[c]["ARI_C"]["std"] for c in order])


def test_fig7_shows_only_conditions_with_a_place_name_par(run):
    ax = plots.fig7_par_names(plots.ResultFolder(run)).axes[0]
    np.testing.assert_allclose([b.get_height() for b in _bars(ax)], [0.82, 0.67])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["SpCoA (latticelm)", "SpCoA (BoS)"]


def test_fig8_per_trial_bars_and_per_step_curves(run):
    fig = plots.fig8_localization(plots.ResultFolder(run))
    ax_e, ax_ear, ax_t = fig.axes[:3]
    conditions = ["mcl_baseline", "lattice/spcoa", "bos/spcoa"]
    for ax, j in ((ax_e, 0), (ax_ear, 1)):
        # method x (trial 0, trial 1, mean)
        heights = np.array([b.get_height() for b in _bars(ax)]).reshape(3, 3)
        for m, cond in enumerate(conditions):
            vals = [LOC[(0, cond)][j], LOC[(1, cond)][j]]
            np.testing.assert_allclose(heights[m], vals + [np.mean(vals)], rtol=1e-6)
    assert [t.get_text() for t in ax_e.get_xticklabels()] == ["0", "1", "mean"]
    loc = np.load(run / "artifacts/trial000/localization.npz")
    lines = {ln.get_label(): ln.get_ydata() for ln in ax_t.lines}
    np.testing.assert_allclose(lines["MCL"], loc["errors_mcl_baseline"])
    np.testing.assert_allclose(lines["SpCoA MCL (latticelm)"], loc["errors_lattice_spcoa"])
    utter = [c for c in ax_t.collections if c.get_label() == "utterance"][0]
    assert [s[0, 0] for s in utter.get_segments()] == [10, 20]


def test_fig11_particles_before_and_after_per_method(run):
    fig = plots.fig11_particles(plots.ResultFolder(run))
    axes = fig.axes
    assert len(axes) == 4  # 2 rows x (latticelm, BoS)
    p = np.load(run / "artifacts/trial000/particles_lattice_spcoa.npz")
    quiver = [c for c in axes[0].collections if hasattr(c, "U")]
    np.testing.assert_allclose(quiver[0].get_offsets(), p["before"][:, :2], rtol=1e-6)
    quiver = [c for c in axes[2].collections if hasattr(c, "U")]
    np.testing.assert_allclose(quiver[0].get_offsets(), p["after"][:, :2], rtol=1e-6)
    true = [ln for ln in axes[2].lines if ln.get_label() == "true pose"][0]
    np.testing.assert_allclose(np.ravel(true.get_xydata()), [1.0, 1.0])
    w = np.exp(p["after_w"] - p["after_w"].max())
    est = [ln for ln in axes[2].lines if ln.get_label().startswith("estimate")][0]
    np.testing.assert_allclose(np.ravel(est.get_xydata()), (w / w.sum()) @ p["after"][:, :2],
                               rtol=1e-5)
    only = plots.fig11_particles(plots.ResultFolder(run, condition="bos/spcoa"))
    assert len(only.axes) == 2


def test_trial_and_condition_select_the_artifacts(run):
    folder = plots.ResultFolder(run, trial=1, condition="bos/spcoa")
    assert folder.condition_dir() == run / "artifacts/trial001/bos_spcoa"
    assert plots.ResultFolder(run).selected() == "lattice/spcoa"
    shutil.rmtree(run / "artifacts/trial000/lattice_spcoa")
    assert plots.ResultFolder(run).selected() == "bos/spcoa"


def test_missing_artifact_skips_only_its_figure_with_a_warning(run):
    (run / "artifacts/trial000/particles_lattice_spcoa.npz").unlink()
    (run / "artifacts/trial000/particles_bos_spcoa.npz").unlink()
    (run / "artifacts/trial000/localization.npz").unlink()
    with pytest.warns(plots.FigureSkipped) as caught:
        written, skipped = plots.render(run, out=run / "png")
    names = sorted(str(w.message).split()[0] for w in caught)
    assert names == ["fig11_particles", "fig8_localization"]
    assert set(skipped) == {"fig8_localization", "fig11_particles"}
    assert "localization.npz" in skipped["fig8_localization"]
    assert set(written) == set(plots.FIGURES) - set(skipped)
    assert all(p.parent == run / "png" for p in written.values())


@pytest.mark.parametrize("figure, remove, named", [
    ("fig4_concepts", "artifacts/map.npz", "map.npz"),
    ("fig4_concepts", "artifacts/trial000/teaching.npz", "teaching.npz"),
    ("fig5_words", "artifacts/trial000/lattice_spcoa/assign.npz", "assign.npz"),
    ("fig5_words", "artifacts/trial000/lattice_spcoa/theta.json", "theta.json"),
    ("fig6_ari", "summary.json", "summary.json"),
    ("fig7_par_names", "summary.json", "summary.json"),
    ("fig8_localization", "results.jsonl", "results.jsonl"),
    ("fig11_particles", "artifacts/trial000/particles_bos_spcoa.npz", "particles_bos_spcoa.npz"),
])
def test_a_figure_asked_for_by_name_names_its_missing_file(run, figure, remove, named):
    (run / remove).unlink()
    condition = "bos/spcoa" if figure == "fig11_particles" else None
    with pytest.raises(SpcoaError, match=f"{named}: missing: expected the artifact") as err:
        plots.render(run, figures=[figure], condition=condition)
    assert str(run / remove) in str(err.value)


def test_malformed_inputs_name_the_file_and_what_is_wrong(run):
    with open(run / "results.jsonl", "a") as f:
        f.write('{"trial": 0, "condition": "x"\n')
    with pytest.raises(SpcoaError, match=r"results.jsonl: line 13: expected one JSON object"):
        plots.render(run, figures=["fig8_localization"])
    np.savez(run / "artifacts/trial000/lattice_spcoa/assign.npz", C=np.full(12, 9), i=np.zeros(12))
    with pytest.raises(SpcoaError, match=r"assign.npz: key 'C': expected concept indices in 0..3"):
        plots.render(run, figures=["fig5_words"])
    np.savez(run / "artifacts/map.npz", occupancy=np.zeros(4), resolution=0.1, origin=np.zeros(3))
    with pytest.raises(SpcoaError, match=r"map.npz: key 'occupancy': expected a non-empty"):
        plots.render(run, figures=["fig4_concepts"])
    (run / "summary.json").write_text("{not json")
    with pytest.raises(SpcoaError, match=r"summary.json: expected JSON"):
        plots.render(run, figures=["fig6_ari"])


def test_folder_errors(tmp_path, run):
    with pytest.raises(SpcoaError, match="expected a result folder"):
        plots.render(tmp_path / "absent")
    with pytest.raises(SpcoaError, match="unknown figure 'fig9'"):
        plots.render(run, figures=["fig9"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.warns(plots.FigureSkipped), \
            pytest.raises(SpcoaError, match="no figure could be drawn"):
        plots.render(empty)


def test_command_prints_one_json_line(run, capsys):
    names = ("fig6_ari", "fig7_par_names")
    assert cli.main(["plot", str(run), "--json", "--figure", names[0], "--figure", names[1],
                     "--dpi", "60"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out == {"figures": {n: str(run / "figures" / f"{n}.png") for n in names}, "skipped": {}}
    (run / "summary.json").unlink()
    assert cli.main(["plot", str(run), "--figure", "fig6_ari"]) == 2
    assert "summary.json: missing" in capsys.readouterr().err
    # without --figure, what is missing is skipped with one line on stderr
    assert cli.main(["plot", str(run), "--dpi", "40"]) == 0
    captured = capsys.readouterr()
    why = f"{run / 'summary.json'}: missing: expected the artifact written by 'spcoa run'"
    assert captured.err.splitlines() == [f"spcoa plot: skipped {n}: {why}" for n in names]
    assert len(captured.out.splitlines()) == 4


def test_the_paper_model_keeps_its_name_through_the_artifacts():
    from spcoa_jax.plots import _condition_of, method_label

    assert _condition_of("bos_spcoa_paper") == "bos/spcoa_paper"
    assert _condition_of("lattice_spcoa") == "lattice/spcoa"
    assert method_label("bos/spcoa_paper", localization=True) == "SpCoA as printed MCL (BoS)"
