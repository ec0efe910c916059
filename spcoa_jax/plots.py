"""The paper's figures (Figs. 4-8, 10, 11) from a ``spcoa run`` folder, a plan's figure from
a ``spcoa navigate --out`` folder and a log run's from a ``spcoa localize --log --out`` folder
(``spcoa plot DIR``).

One function per figure; each takes a :class:`ResultFolder`, reads only the files it needs and
returns a matplotlib ``Figure`` (drawn without pyplot, so no global state and no display).
A file a figure needs that is absent or malformed raises :class:`SpcoaError` naming it.
:func:`render` writes every figure it can into ``DIR/figures/``: a figure whose inputs are
missing is skipped with a warning (a DPM-only sweep has no localization, say), unless it was
asked for by name, when the missing file is an error. Each PNG is written atomically.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from spcoa_jax.concepts.store import load_theta
from spcoa_jax.errors import SpcoaError
from spcoa_jax.experiments.online import ONLINE_JSON
from spcoa_jax.experiments.results import BASELINE
from spcoa_jax.localize.log_run import LOG_RUN_JSON, LOG_RUN_NPZ
from spcoa_jax.metrics import EAR_THRESHOLD_M
from spcoa_jax.navigate.store import NAVIGATION_JSON, NAVIGATION_NPZ
from spcoa_jax.speech.syllables import kana_to_syllables, syllables_to_romaji

SEGMENTATIONS = {"lattice": "latticelm", "nbest1": "1-best NPYLM", "bos": "BoS"}
"""Segmentation method -> the paper's name for it (Table V)."""
MODELS = {"spcoa": "SpCoA", "spcoa_paper": "SpCoA as printed", "dpm": "DPM"}
"""Clustering model -> the paper's name for it (Fig. 6)."""
_SEG_COLOUR = {"lattice": "tab:red", "nbest1": "tab:blue", "bos": "tab:green"}
_OTHER_COLOURS = ("tab:purple", "tab:orange", "tab:brown", "tab:olive", "tab:cyan", "tab:pink")
_NO_POSITIONS = {"dpm"}  # models without position distributions i_t
_FREE_THRESH = 0.196  # ROS map_server's default, as spcoa_jax.robot.grid.free_mask


class FigureSkipped(UserWarning):
    """A figure :func:`render` left out because a file it needs is missing or malformed."""


class ResultFolder(NamedTuple):
    """A folder written by ``spcoa run``, and which trial and condition the per-trial figures show.

    condition: ``"<seg>/spcoa"``; None = the first one with artifacts, in the paper's order
    (latticelm, 1-best NPYLM, BoS).
    """

    root: Path
    trial: int = 0
    condition: str | None = None

    def trial_dir(self) -> Path:
        return self.root / "artifacts" / f"trial{self.trial:03d}"

    def spcoa_conditions(self) -> list[str]:
        """The ``<seg>/spcoa`` conditions with a folder in this trial's artifacts, paper order."""
        found = [_condition_of(p.name) for p in self.trial_dir().glob("*_spcoa") if p.is_dir()]
        return sorted(found, key=condition_order)

    def selected(self) -> str:
        """The condition the per-trial figures show."""
        if self.condition is not None:
            return self.condition
        found = self.spcoa_conditions()
        if not found:
            raise SpcoaError("missing: expected a '<seg>_spcoa' folder of Θ from 'spcoa run'",
                             path=self.trial_dir())
        return found[0]

    def condition_dir(self) -> Path:
        return self.trial_dir() / self.selected().replace("/", "_")


def condition_order(condition: str):
    """Sort key: plain MCL first, then the paper's order of models and segmentation methods."""
    seg, _, model = condition.partition("/")
    return (condition != BASELINE, _rank(MODELS, model), _rank(SEGMENTATIONS, seg), condition)


def _rank(table: dict, name: str) -> int:
    return list(table).index(name) if name in table else len(table)


def method_label(condition: str, localization: bool = False) -> str:
    """``lattice/spcoa`` -> ``SpCoA (latticelm)`` (``SpCoA MCL (latticelm)`` for Fig. 8)."""
    if condition == BASELINE:
        return "MCL"
    seg, _, model = condition.partition("/")
    name = MODELS.get(model, model) + (" MCL" if localization else "")
    return f"{name} ({SEGMENTATIONS.get(seg, seg)})"


def method_colour(condition: str) -> tuple:
    """RGBA: one hue per segmentation method in every figure, paler for DPM; plain MCL grey."""
    if condition == BASELINE:
        return to_rgba("0.45")
    seg, _, model = condition.partition("/")
    hue = _SEG_COLOUR.get(seg) or _OTHER_COLOURS[sum(map(ord, seg)) % len(_OTHER_COLOURS)]
    return to_rgba(hue, 0.45 if model == "dpm" else 1.0)


def display_word(word: str) -> str:
    """A vocabulary word as the paper writes it: kana become romaji (``だいどころ`` -> ``daidokoro``),
    so every label renders with matplotlib's default font."""
    if word.isascii():
        return word
    try:
        return syllables_to_romaji(kana_to_syllables(word))
    except SpcoaError:
        return word


# --- reading the folder ---------------------------------------------------------------------

def _need(path: Path) -> Path:
    if not path.is_file():
        raise SpcoaError("missing: expected the artifact written by 'spcoa run'", path=path)
    return path


def _npz(path: Path, keys=()) -> dict[str, np.ndarray]:
    _need(path)
    try:
        with np.load(path) as z:
            data = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError, AttributeError) as err:  # AttributeError: a bare .npy array
        raise SpcoaError(f"expected a .npz archive ({err})", path=path) from err
    for k in keys:
        if k not in data:
            raise SpcoaError(f"missing array, expected {', '.join(keys)}", path=path, key=k)
    return data


def _expect(cond: bool, what: str, path: Path, key: str) -> None:
    if not cond:
        raise SpcoaError(f"expected {what}", path=path, key=key)


def _json(path: Path):
    text = _need(path).read_text(encoding="utf-8")
    try:
        return json.loads(text)
    except ValueError as err:
        raise SpcoaError(f"expected JSON ({err})", path=path) from err


def _summary(folder: ResultFolder) -> dict:
    path = folder.root / "summary.json"
    summary = _json(path)
    _expect(isinstance(summary, dict), "an object mapping conditions to metrics", path, "summary")
    return summary


def _results(folder: ResultFolder) -> list[dict]:
    """The rows of results.jsonl; each must name its trial and condition."""
    path = _need(folder.root / "results.jsonl")
    rows = []
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError as err:
            raise SpcoaError(f"expected one JSON object per line ({err})", path=path,
                             line=n) from err
        if not isinstance(row, dict) or not {"trial", "condition"} <= row.keys():
            raise SpcoaError("expected an object with 'trial' and 'condition'", path=path, line=n)
        rows.append(row)
    return rows


class _Map(NamedTuple):
    occupancy: np.ndarray  # [H, W], row 0 = lowest y
    extent: tuple          # (x0, x1, y0, y1) in metres, for imshow
    view: tuple            # (x0, x1, y0, y1): the free space plus a margin


def _map(folder: ResultFolder) -> _Map:
    path = folder.root / "artifacts" / "map.npz"
    m = _npz(path, ("occupancy", "resolution", "origin"))
    occ, res, origin = m["occupancy"], float(m["resolution"]), np.ravel(m["origin"])
    _expect(occ.ndim == 2 and min(occ.shape) > 0, "a non-empty [H, W] grid", path, "occupancy")
    _expect(res > 0, "a positive cell size in metres", path, "resolution")
    _expect(origin.size == 3, "the pose (x, y, yaw) of the lower-left corner", path, "origin")
    return _grid_map(occ, res, origin)


def _grid_map(occ: np.ndarray, res: float, origin: np.ndarray) -> _Map:
    """The map drawn from cell [0, 0] at ``origin``, viewed around its free space."""
    h, w = occ.shape
    extent = (origin[0], origin[0] + w * res, origin[1], origin[1] + h * res)
    rows, cols = np.nonzero(occ < _FREE_THRESH)
    if rows.size == 0:
        return _Map(occ, extent, extent)
    pad = max(3 * res, 0.3)
    view = (origin[0] + cols.min() * res - pad, origin[0] + (cols.max() + 1) * res + pad,
            origin[1] + rows.min() * res - pad, origin[1] + (rows.max() + 1) * res + pad)
    return _Map(occ, extent, view)


def _panel_width(grid: _Map, height: float) -> float:
    """Inches wide a map panel ``height`` inches tall needs (plus room for its axis labels)."""
    aspect = (grid.view[1] - grid.view[0]) / (grid.view[3] - grid.view[2])
    return float(np.clip(height * aspect, 0.4 * height, 2.5 * height)) + 0.8


def _draw_map(ax, grid: _Map) -> None:
    ax.imshow(grid.occupancy, cmap="gray_r", vmin=0.0, vmax=1.0, origin="lower",
              extent=grid.extent, interpolation="nearest")
    ax.set_xlim(grid.view[:2])
    ax.set_ylim(grid.view[2:])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _concepts(folder: ResultFolder):
    """(Θ, vocab, C, i) of the selected condition, with the assignments checked against Θ."""
    cdir = folder.condition_dir()
    for name in ("theta.npz", "theta.json"):
        _need(cdir / name)
    theta, vocab, _, _ = load_theta(cdir)
    path = cdir / "assign.npz"
    a = _npz(path, ("C", "i"))
    C, i = a["C"].astype(int).ravel(), a["i"].astype(int).ravel()
    L, K = theta.log_phi.shape
    _expect(C.size == i.size, "C and i of the same length", path, "i")
    _expect(C.size == 0 or (C.min() >= 0 and C.max() < L), f"concept indices in 0..{L - 1}",
            path, "C")
    _expect(i.size == 0 or (i.min() >= 0 and i.max() < K),
            f"position-distribution indices in 0..{K - 1}", path, "i")
    return theta, vocab, C, i


def _label_colours(n: int) -> list:
    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(j % cmap.N) for j in range(n)]


# --- the figures ----------------------------------------------------------------------------

def ellipse(mu, Sigma, n_sigma: float = 2.0, **style) -> Ellipse:
    """The n-σ contour {x : (x − μ)ᵀ Σ⁻¹ (x − μ) = n²} of N(μ, Σ) (eqs. 7-8) as a patch."""
    vals, vecs = np.linalg.eigh(np.asarray(Sigma, np.float64))
    vals = np.maximum(vals, 0.0)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    return Ellipse(tuple(np.asarray(mu, np.float64)), 2 * n_sigma * np.sqrt(vals[1]),
                   2 * n_sigma * np.sqrt(vals[0]), angle=angle, **style)


def fig4_concepts(folder: ResultFolder) -> Figure:
    """Figs. 4/10: the used position distributions N(μ_k, Σ_k) as 2-σ ellipses with their index
    k on the map, and the teaching positions x_t coloured by their true label. An ellipse takes
    the colour of the true label most of its data carry, so a recovered place reads at a glance."""
    grid = _map(folder)
    theta, _, _, i = _concepts(folder)
    tpath = folder.trial_dir() / "teaching.npz"
    t = _npz(tpath, ("x", "labels"))
    x, labels = t["x"], t["labels"].astype(int).ravel()
    _expect(x.ndim == 2 and x.shape[1] >= 2 and x.shape[0] == labels.size,
            "x [N, 2] and labels [N]", tpath, "x")
    _expect(labels.size > 0 and labels.min() >= 0, "labels [N] >= 0", tpath, "labels")
    _expect(i.size == labels.size, f"one index i per teaching position ({labels.size})",
            folder.condition_dir() / "assign.npz", "i")
    names = np.unique(labels)
    colours = dict(zip(names, _label_colours(names.size)))
    fig = Figure(figsize=(_panel_width(grid, 6.0) + 1.8, 6.8), layout="constrained")
    ax = fig.add_subplot()
    _draw_map(ax, grid)
    for lab in names:
        sel = labels == lab
        ax.scatter(x[sel, 0], x[sel, 1], s=14, color=colours[lab], label=f"label {lab}", zorder=3)
    mu, Sigma = np.asarray(theta.mu), np.asarray(theta.Sigma)
    for k in np.unique(i):
        colour = colours[np.bincount(labels[i == k]).argmax()]
        ax.add_patch(ellipse(mu[k], Sigma[k], fill=False, lw=2.0, ec=colour, zorder=4))
        ax.annotate(str(k), mu[k, :2], xytext=(10, 10), textcoords="offset points", fontsize=9,
                    ha="center", va="center", zorder=5,
                    bbox=dict(boxstyle="round,pad=0.25", fc="white", ec=colour),
                    arrowprops=dict(arrowstyle="-", color=colour, lw=1.0))
    ax.legend(title="teaching data", loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              ncol=1 + names.size // 20)
    ax.set_title(f"Learning result of the position distributions (2σ, index k)\n"
                 f"{method_label(folder.selected())}, trial {folder.trial}", fontsize=10)
    return fig


def _heat(ax, p: np.ndarray, xlabels, ylabels, title: str) -> None:
    """Rows of probabilities ``p`` (some entries of each distribution) as a heat map; the mass
    of the entries not shown is written on the right."""
    vmax = max(float(p.max()), 1e-9)
    ax.imshow(p, cmap="Blues", vmin=0.0, vmax=vmax, aspect="auto", interpolation="nearest")
    ax.set_xticks(range(len(xlabels)), xlabels, rotation=90, fontsize=8)
    ax.set_yticks(range(len(ylabels)), ylabels, fontsize=8)
    ax.set_title(title, fontsize=10)
    for (r, c), v in np.ndenumerate(p):
        if v >= 0.05:
            ax.text(c, r, f"{v:.2f}".lstrip("0"), ha="center", va="center", fontsize=6,
                    color="white" if v > 0.6 * vmax else "black")
    rest = ax.twinx()
    rest.set_ylim(ax.get_ylim())
    rest.set_yticks(range(len(ylabels)), [f"{v:.2f}" for v in np.clip(1.0 - p.sum(1), 0.0, 1.0)],
                    fontsize=7)
    rest.set_ylabel("not shown", fontsize=8)


def fig5_words(folder: ResultFolder, top: int = 5) -> Figure:
    """Fig. 5 / Table VI: for each used concept l, W_l over the words that are among some used
    concept's ``top`` words (top) and φ_l over the used position distributions (bottom)."""
    theta, vocab, C, i = _concepts(folder)
    concepts, dists = np.unique(C), np.unique(i)
    W = np.exp(np.asarray(theta.log_W, np.float64))[concepts]
    phi = np.exp(np.asarray(theta.log_phi, np.float64))[concepts]
    words: list[int] = []
    for row in W:
        words += [int(v) for v in np.argsort(-row, kind="stable")[:top] if v not in words]
    rows = [f"C={l}" for l in concepts]
    width = max(8.0, 2.5 + 0.3 * max(len(words), len(dists)))
    fig = Figure(figsize=(width, 2.5 + 0.5 * len(concepts)), layout="constrained")
    ax_w, ax_phi = fig.subplots(2, 1)
    _heat(ax_w, W[:, words], [display_word(vocab[v]) for v in words], rows,
          r"$W_l$: probabilities of the names of places (top words of each concept)")
    _heat(ax_phi, phi[:, dists], [str(k) for k in dists], rows,
          r"$\phi_l$: probabilities of the indices $i_t = k$ of the position distributions")
    ax_phi.set_xlabel("index k of the position distribution")
    fig.suptitle(f"Learning result of W (top) and φ (bottom), "
                 f"{method_label(folder.selected())}, trial {folder.trial}", fontsize=11)
    return fig


def _metric(summary: dict, name: str) -> dict[str, tuple[float, float, int]]:
    """condition -> (mean, std, n) of one metric, for the conditions that have it, paper order."""
    out = {}
    for cond in sorted(summary, key=condition_order):
        m = summary[cond].get(name) if isinstance(summary[cond], dict) else None
        if isinstance(m, dict) and isinstance(m.get("mean"), (int, float)):
            out[cond] = (float(m["mean"]), float(m.get("std", 0.0)), int(m.get("n", 1)))
    return out


def _bars(ax, xs, values: dict[str, tuple[float, float, int]], width: float, hatch=None,
          label=None) -> None:
    """One bar per condition at ``xs``: the mean, with its std as error bar and written on top."""
    means = [v[0] for v in values.values()]
    bars = ax.bar(xs, means, width, yerr=[v[1] for v in values.values()], capsize=3,
                  color=[method_colour(c) for c in values], edgecolor="black", hatch=hatch,
                  label=label)
    ax.bar_label(bars, labels=[f"{m:.2f}" for m in means], padding=2, fontsize=7)


def fig6_ari(folder: ResultFolder) -> Figure:
    """Fig. 6: ARI of the concepts C_t and of the position distributions i_t per method, mean
    and std over trials (summary.json). The words-only DPM has no i_t, so no ARI_i bar."""
    summary = _summary(folder)
    ari_C, ari_i = _metric(summary, "ARI_C"), _metric(summary, "ARI_i")
    _expect(bool(ari_C), "at least one condition with ARI_C", folder.root / "summary.json", "ARI_C")
    conditions = list(ari_C)
    with_i = [c for c in conditions if c in ari_i and c.partition("/")[2] not in _NO_POSITIONS]
    fig = Figure(figsize=(max(6.0, 1.3 * len(conditions) + 2), 4.2), layout="constrained")
    ax = fig.add_subplot()
    _bars(ax, [j - 0.2 * (c in with_i) for j, c in enumerate(conditions)], ari_C, 0.4,
          label=r"ARI of $C_t$ (spatial concepts)")
    if with_i:
        _bars(ax, [conditions.index(c) + 0.2 for c in with_i], {c: ari_i[c] for c in with_i}, 0.4,
              hatch="//", label=r"ARI of $i_t$ (position distributions)")
    ax.set_xticks(range(len(conditions)), [method_label(c) for c in conditions], rotation=20,
                  ha="right")
    ax.set_ylabel(f"ARI (mean ± std, n = {max(v[2] for v in ari_C.values())} trials)")
    ax.set_ylim(min(0.0, min(v[0] - v[1] for v in ari_C.values())), 1.1)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Comparison of the accuracy rates of the estimation results\nof spatial concepts",
                 fontsize=10)
    return fig


def fig7_par_names(folder: ResultFolder) -> Figure:
    """Fig. 7: PAR of the word each method considers the name of a place (summary.json)."""
    summary = _summary(folder)
    par = _metric(summary, "PAR_name")
    _expect(bool(par), "at least one condition with PAR_name", folder.root / "summary.json",
            "PAR_name")
    fig = Figure(figsize=(max(4.5, 1.2 * len(par) + 1.5), 4.0), layout="constrained")
    ax = fig.add_subplot()
    _bars(ax, range(len(par)), par, 0.6)
    ax.set_xticks(range(len(par)), [method_label(c) for c in par], rotation=20, ha="right")
    ax.set_ylabel(f"PAR (mean ± std, n = {max(v[2] for v in par.values())} trials)")
    ax.set_ylim(min(0.0, min(v[0] - v[1] for v in par.values())), 1.05)
    ax.set_title("PAR scores for the word considered\nthe name of a place", fontsize=10)
    return fig


def _per_trial(ax, rows: list[dict], key: str, conditions: list[str], trials: list[int]) -> None:
    """Grouped bars of one metric: a group per trial and a last group with the mean ± std."""
    width = 0.8 / len(conditions)
    for j, cond in enumerate(conditions):
        by_trial = {int(r["trial"]): float(r[key]) for r in rows
                    if r["condition"] == cond and r.get(key) is not None}
        vals = np.array([by_trial.get(t, np.nan) for t in trials])
        xs = np.arange(len(trials) + 1) + (j - (len(conditions) - 1) / 2) * width
        style = dict(color=method_colour(cond), edgecolor="black", linewidth=0.5)
        ax.bar(xs[:-1], vals, width, label=method_label(cond, localization=True), **style)
        if by_trial:
            ax.bar(xs[-1], np.nanmean(vals), width, yerr=np.nanstd(vals), capsize=3, **style)
    ax.set_xticks(range(len(trials) + 1), [str(t) for t in trials] + ["mean"])
    ax.set_xlabel("trial")


def fig8_localization(folder: ResultFolder) -> Figure:
    """Fig. 8: estimation error (eq. 24, mean over steps) and EAR per trial of plain MCL and each
    SpCoA MCL (results.jsonl), and the per-step error e_t of one trial (localization.npz)."""
    rpath = folder.root / "results.jsonl"
    rows = [r for r in _results(folder) if r.get("loc_error_m") is not None]
    _expect(bool(rows), "rows with loc_error_m", rpath, "loc_error_m")
    conditions = sorted({r["condition"] for r in rows}, key=condition_order)
    trials = sorted({int(r["trial"]) for r in rows})
    lpath = folder.trial_dir() / "localization.npz"
    loc = _npz(lpath, ("utter_steps",))
    curves = {k[len("errors_"):]: v.ravel() for k, v in loc.items() if k.startswith("errors_")}
    _expect(bool(curves), "per-step errors 'errors_<name>' [T]", lpath, "errors_mcl_baseline")
    fig = Figure(figsize=(max(9.0, 0.45 * len(conditions) * (len(trials) + 1) + 3), 9.0),
                 layout="constrained")
    ax_e, ax_ear, ax_t = fig.subplots(3, 1)
    _per_trial(ax_e, rows, "loc_error_m", conditions, trials)
    ax_e.set_ylabel("estimation error [m]")
    ax_e.legend(fontsize=8, ncol=len(conditions), loc="lower left", bbox_to_anchor=(0.0, 1.0))
    _per_trial(ax_ear, rows, "EAR", conditions, trials)
    ax_ear.set_ylabel(f"EAR (error < {EAR_THRESHOLD_M:g} m)")
    ax_ear.set_ylim(0.0, 1.05)
    for name, e in sorted(curves.items(), key=lambda kv: condition_order(_condition_of(kv[0]))):
        cond = _condition_of(name)
        ax_t.plot(np.arange(e.size), e, color=method_colour(cond), lw=1.2,
                  label=method_label(cond, localization=True))
    ax_t.vlines(np.ravel(loc["utter_steps"]), 0.0, 1.0, transform=ax_t.get_xaxis_transform(),
                colors="0.75", lw=0.6, zorder=0, label="utterance")
    ax_t.axhline(EAR_THRESHOLD_M, color="0.3", ls=":", lw=0.8)
    ax_t.set_xlabel("time step t")
    ax_t.set_ylabel(r"$e_t$ [m]")
    ax_t.set_title(f"per-step estimation error $e_t$, trial {folder.trial} (grey: utterances, "
                   f"dotted: {EAR_THRESHOLD_M:g} m)", fontsize=9)
    fig.suptitle("Results of estimation errors and EARs of self-localization", fontsize=11)
    return fig


def _condition_of(artifact_name: str) -> str:
    """``lattice_spcoa`` (an artifact name) -> ``lattice/spcoa`` (``bos_spcoa_paper`` ->
    ``bos/spcoa_paper``: the methods' names hold no ``_``); ``mcl_baseline`` stays."""
    if artifact_name == BASELINE:
        return BASELINE
    seg, _, model = artifact_name.partition("_")
    return f"{seg}/{model}"


def _particles(ax, grid: _Map, x: np.ndarray, log_w: np.ndarray, x_true: np.ndarray,
               title: str) -> None:
    """Particles as arrows (pose and heading), opaque in proportion to their normalized weight."""
    _draw_map(ax, grid)
    log_w = np.asarray(log_w, np.float64)  # float32 arithmetic can put an alpha at 1 + 1e-7
    w = np.exp(log_w - np.max(log_w)) if np.isfinite(np.max(log_w)) else np.ones_like(log_w)
    w = w / w.sum()
    colour = np.zeros((x.shape[0], 4))
    colour[:, 0] = 0.85
    colour[:, 3] = np.clip(0.15 + 0.85 * w / w.max(), 0.0, 1.0)
    span = max(grid.view[1] - grid.view[0], grid.view[3] - grid.view[2])
    ax.quiver(x[:, 0], x[:, 1], np.cos(x[:, 2]), np.sin(x[:, 2]), color=colour, angles="xy",
              scale_units="xy", scale=40.0 / span, width=0.004, zorder=3)
    mean = w @ x[:, :2]
    ax.plot(*mean, "x", color="tab:blue", ms=9, mew=2, zorder=2, label="estimate (weighted mean)")
    ax.plot(*x_true[:2], "*", color="lime", mec="black", ms=14, zorder=4, label="true pose")
    ax.set_title(title, fontsize=9)


def fig11_particles(folder: ResultFolder) -> Figure:
    """Fig. 11: the particles of SpCoA MCL just before (top) and just after (bottom) the first
    utterance, darker = heavier, with the weighted-mean estimate and the true pose; one column
    per segmentation method (or only the selected condition)."""
    grid = _map(folder)
    if folder.condition:
        paths = [folder.trial_dir() / f"particles_{folder.condition.replace('/', '_')}.npz"]
    else:
        paths = sorted(folder.trial_dir().glob("particles_*.npz"),
                       key=lambda p: condition_order(_condition_of(p.stem[len("particles_"):])))
    conditions = [_condition_of(p.stem[len("particles_"):]) for p in paths]
    if not paths:
        raise SpcoaError("missing: expected particles_<seg>_spcoa.npz from 'spcoa run'",
                         path=folder.trial_dir())
    data = [_npz(p, ("before", "after", "before_w", "after_w", "x_true", "step")) for p in paths]
    for p, d in zip(paths, data):
        for k in ("before", "after"):
            _expect(d[k].ndim == 2 and d[k].shape[1] == 3 and d[k].shape[0] == d[k + "_w"].size > 0,
                    f"{k} [M, 3] poses and {k}_w [M] log-weights", p, k)
    fig = Figure(figsize=(_panel_width(grid, 4.0) * len(data), 9.2), layout="constrained")
    axes = fig.subplots(2, len(data), squeeze=False)
    for col, (cond, d) in enumerate(zip(conditions, data)):
        step, x_true = int(d["step"]), np.ravel(d["x_true"])
        _particles(axes[0, col], grid, d["before"], d["before_w"].ravel(), x_true,
                   f"{method_label(cond, localization=True)}\nbefore the utterance (t = {step})")
        _particles(axes[1, col], grid, d["after"], d["after_w"].ravel(), x_true,
                   f"after the utterance (t = {step})")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2,
               fontsize=8)
    fig.suptitle(f"States of particles before (top) and after (bottom) the utterance, "
                 f"trial {folder.trial}", fontsize=11)
    return fig


def fig_navigation(folder: ResultFolder) -> Figure:
    """A plan of ``spcoa navigate --out``: the planning grid, the goal density p(x | S, Θ) of the
    command, the goal concept's position distributions (2σ ellipses, line width ∝ φ_lk) and the
    path from its start (circle) to its end (star)."""
    path = folder.root / NAVIGATION_NPZ
    z = _npz(path, ("free", "resolution", "origin", "path", "log_goal", "mu", "Sigma", "phi"))
    free, res, origin = z["free"].astype(bool), float(z["resolution"]), np.ravel(z["origin"])
    _expect(free.ndim == 2 and z["log_goal"].shape == free.shape,
            "free [H, W] and log_goal [H, W] of one grid", path, "log_goal")
    xy = z["path"]
    _expect(xy.ndim == 2 and xy.shape[1] == 2 and len(xy) > 0, "a path [n, 2] in metres", path,
            "path")
    result = _json(folder.root / NAVIGATION_JSON)
    grid = _grid_map((~free).astype(np.float32), res, origin)
    fig = Figure(figsize=(_panel_width(grid, 6.0) + 2.2, 6.6), layout="constrained")
    ax = fig.add_subplot()
    _draw_map(ax, grid)
    log_goal = z["log_goal"]
    density = np.exp(log_goal - np.max(log_goal[np.isfinite(log_goal)], initial=0.0))
    shown = ax.imshow(np.ma.masked_less(density, 1e-3), cmap="Oranges", origin="lower",
                      extent=grid.extent, alpha=0.7, vmin=0.0, vmax=1.0, interpolation="nearest")
    fig.colorbar(shown, ax=ax, shrink=0.6, label="p(x | words) / max")
    for mu, Sigma, phi in zip(z["mu"], z["Sigma"], z["phi"]):
        ax.add_patch(ellipse(mu, Sigma, fill=False, ec="tab:red", lw=0.5 + 3.0 * float(phi),
                             zorder=4))
    ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=2.0, zorder=5, label="path")
    ax.plot(*xy[0], "o", color="tab:blue", ms=8, zorder=6, label="start")
    ax.plot(*xy[-1], "*", color="tab:red", ms=14, zorder=6, label="end")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    name = result.get("name", {})
    said = " ".join(display_word(w) for w in str(result.get("said", "")).split())
    ax.set_title(f"'{said}' → concept {result.get('goal_concept', '?')} "
                 f"({display_word(name.get('romaji', '?'))}), {result.get('method', '')}, "
                 f"{result.get('length_m', float('nan')):.1f} m", fontsize=10)
    return fig


def fig_log_run(folder: ResultFolder) -> Figure:
    """A laser log's run of ``spcoa localize --log --out``: the map with the log's reference
    trajectory and the filter's estimate (left), and the error per scan against the 0.5 m of
    EAR, with global localization's convergence step (right)."""
    path = folder.root / LOG_RUN_NPZ
    z = _npz(path, ("occupancy", "unknown", "resolution", "origin", "reference", "estimates",
                    "errors"))
    occ, ref, est, err = z["occupancy"], z["reference"], z["estimates"], z["errors"]
    _expect(occ.ndim == 2 and ref.shape == est.shape and ref.shape[0] == err.shape[0],
            "a grid [H, W], and reference, estimates [T, 3] and errors [T] of one run", path,
            "estimates")
    result = _json(folder.root / LOG_RUN_JSON)
    shown = np.where(z["unknown"].astype(bool), 0.5, occ)
    grid = _grid_map(shown, float(z["resolution"]), np.ravel(z["origin"]))
    width = _panel_width(grid, 5.5)
    fig = Figure(figsize=(width + 5.5, 5.8), layout="constrained")
    ax_map, ax_err = fig.subplots(1, 2, width_ratios=[width, 5.0])
    _draw_map(ax_map, grid)
    ax_map.plot(ref[:, 0], ref[:, 1], color="tab:green", lw=1.2, label="reference (corrected)")
    ax_map.plot(est[:, 0], est[:, 1], color="tab:red", lw=0.8, ls="--", label="MCL estimate")
    ax_map.plot(*ref[0, :2], "o", color="tab:green", ms=6)
    ax_map.legend(loc="upper left", fontsize=8)
    steps = np.arange(err.size)
    ax_err.semilogy(steps, np.maximum(err, 1e-3), color="tab:red", lw=0.8)
    ax_err.axhline(EAR_THRESHOLD_M, color="k", lw=0.8, ls=":", label=f"{EAR_THRESHOLD_M} m (EAR)")
    first = (result.get("per_seed", {}).get("converged_step") or [None])[0]
    if first is not None:
        ax_err.axvline(first, color="tab:blue", lw=0.8, label=f"converged, scan {first}")
    ax_err.set_xlabel("scan")
    ax_err.set_ylabel("position error [m]")
    ax_err.legend(loc="upper right", fontsize=8)
    kind = "global localization" if result.get("global") else "tracking"
    name = Path(str(result.get("log", "log"))).name
    ax_err.set_title(f"{name}, {kind}: mean {float(np.mean(err)):.3f} m, "
                     f"EAR {float(np.mean(err < EAR_THRESHOLD_M)):.3f}", fontsize=10)
    return fig


def fig_online(folder: ResultFolder) -> Figure:
    """Online learning's run of ``spcoa learn --online --out``, as the authors plot SpCoSLAM's:
    ARI_C of the selected particle after each teaching event (left, where the data has labels)
    and the seconds each step took (right; the first compiles)."""
    path = folder.root / ONLINE_JSON
    result = _json(path)
    per_step = result.get("per_step") if isinstance(result, dict) else None
    _expect(isinstance(per_step, dict) and isinstance(per_step.get("seconds"), list)
            and len(per_step["seconds"]) > 0, "per_step with a list of seconds", path,
            "per_step")
    seconds = np.asarray(per_step["seconds"], float)
    steps = np.arange(1, seconds.size + 1)
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    ax_ari, ax_time = fig.subplots(1, 2)
    if "ARI_C" in per_step:
        ax_ari.plot(steps, per_step["ARI_C"], color="tab:red", lw=1.2, label="ARI_C")
        ax_ari.set_ylim(-0.1, 1.02)
    ax_ari.plot(steps, np.asarray(per_step["concepts"], float) / max(per_step["concepts"]),
                color="tab:gray", lw=0.8, ls="--",
                label=f"concepts / {max(per_step['concepts'])}")
    ax_ari.set_xlabel("teaching event")
    ax_ari.legend(loc="lower right", fontsize=8)
    name = Path(str(result.get("data", ""))).name
    ax_ari.set_title(f"{name}: R = {result.get('particles')}, lag {result.get('lag')}", fontsize=10)
    ax_time.semilogy(steps, seconds, color="tab:blue", lw=0.8)
    ax_time.set_xlabel("teaching event")
    ax_time.set_ylabel("seconds a step")
    ax_time.set_title(f"{seconds.sum():.1f} s in all", fontsize=10)
    return fig


FIGURES = {
    "fig4_concepts": fig4_concepts,
    "fig5_words": fig5_words,
    "fig6_ari": fig6_ari,
    "fig7_par_names": fig7_par_names,
    "fig8_localization": fig8_localization,
    "fig11_particles": fig11_particles,
}
"""Figure name (the PNG's file name) -> the function that draws it, for a ``spcoa run`` folder."""
NAVIGATION_FIGURES = {"navigation": fig_navigation}
"""The same for a ``spcoa navigate --out`` folder (one that holds ``navigation.npz``)."""
LOG_FIGURES = {"log_run": fig_log_run}
"""The same for a ``spcoa localize --log --out`` folder (one that holds ``log_run.npz``)."""
ONLINE_FIGURES = {"online": fig_online}
"""The same for a ``spcoa learn --online --out`` folder (one that holds ``online.json``)."""


def save_png(fig: Figure, path: Path, dpi: int = 150) -> Path:
    """Write ``fig`` as PNG via a temporary file, so a reader never sees half an image."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png", dpi=dpi)
    os.replace(tmp, path)
    return path


def render(root, out=None, figures=None, trial: int = 0, condition: str | None = None,
           dpi: int = 150) -> tuple[dict[str, Path], dict[str, str]]:
    """Draw ``figures`` (default all of :data:`FIGURES`) of the result folder ``root`` into
    ``out`` (default ``root/figures``) -> ({name: png path}, {skipped name: why}).

    With ``figures=None`` a figure whose inputs are missing is skipped with a warning; a figure
    named in ``figures`` that cannot be drawn raises :class:`SpcoaError`, as does a folder from
    which no figure can be drawn.
    """
    root = Path(root)
    if not root.is_dir():
        raise SpcoaError("expected a result folder written by 'spcoa run --out', "
                         "'spcoa navigate --out', 'spcoa localize --log --out' or "
                         "'spcoa learn --online --out'", path=root)
    kinds = (NAVIGATION_FIGURES if (root / NAVIGATION_NPZ).is_file() else
             LOG_FIGURES if (root / LOG_RUN_NPZ).is_file() else
             ONLINE_FIGURES if (root / ONLINE_JSON).is_file() else FIGURES)
    for name in figures or ():
        if name not in kinds:
            raise SpcoaError(f"unknown figure {name!r} for this folder, expected one of "
                             f"{', '.join(kinds)}", key="figure")
    folder = ResultFolder(root, trial, condition)
    out = Path(out) if out is not None else root / "figures"
    written, skipped = {}, {}
    for name in figures or kinds:
        try:
            fig = kinds[name](folder)
        except SpcoaError as err:
            if figures:
                raise
            skipped[name] = str(err)
            warnings.warn(f"{name} skipped: {err}", FigureSkipped, stacklevel=2)
            continue
        written[name] = save_png(fig, out / f"{name}.png", dpi)
    if not written:
        raise SpcoaError("no figure could be drawn: " + "; ".join(skipped.values()), path=root)
    return written, skipped
