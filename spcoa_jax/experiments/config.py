"""The experiment config: a typed schema read from TOML (``tomllib``), with ``--set`` overrides.

A config is sections of typed keys; every key has a default, so a file names only what differs.
Unknown sections or keys, values of the wrong type, out-of-range choices and a dataset folder
that does not exist raise :class:`~spcoa_jax.errors.SpcoaError` naming the file and the dotted
key. ``--set section.key=value`` parses ``value`` as a TOML value (``gibbs.chains=256``,
``speech.methods=["lattice","bos"]``); a bare word that is not TOML is taken as a string
(``dataset.path=/data/SIGVerseV2``).

A ``[sweep]`` table maps dotted keys to lists of values: the runner runs every combination as
its own result folder (see :mod:`spcoa_jax.experiments.runner`).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spcoa_jax.concepts.fit import SELECTIONS, WORD_MODES, ModelSpec
from spcoa_jax.concepts.gibbs import SAMPLERS, SWITCH_STARTS
from spcoa_jax.concepts.online import OnlineSettings
from spcoa_jax.data import sigverse_v2
from spcoa_jax.errors import SpcoaError
from spcoa_jax.localize.presets import CONCEPT_MCL
from spcoa_jax.speech.lattice_folder import FORMATS
from spcoa_jax.speech.segment import METHODS, TYPE_MOVES
from spcoa_jax.tomlfile import read_toml

MODELS = ("spcoa", "spcoa_paper", "dpm")
"""Spatial-concept models: the engine's SpCoA (positions and words), the paper's model as printed,
and the words-only DPM baseline (experiments/learning.py, ``model_spec``)."""
SOURCES = ("room", "floor", "dataset")
DEV_FIRST_TRIAL = 1000
"""The first development trial (``spcoa run --dev``): settings are chosen on trials from here,
apart from the evaluation trials 0 .. 999 that results are reported on."""
POSITIONS = ("smoother", "dataset", "true")


@dataclass(frozen=True)
class Experiment:
    name: str = "experiment"
    seed: int = 0            # root key = PRNGKey(seed); trial t uses fold_in(root, t)
    trials: int = 10
    first_trial: int = 0     # the trials run: first_trial .. first_trial + trials − 1; the
                             # evaluation trials start at 0, development ones at DEV_FIRST_TRIAL
    out: str = "results/experiment"
    batch: int = 4           # trials computed together (memory stays bounded as trials grow)
    workers: int = 2         # threads learning trials side by side (1: one after another)


@dataclass(frozen=True)
class World:
    source: str = "room"     # "room" | "floor" (built-in, generated per trial) | "dataset"


@dataclass(frozen=True)
class Dataset:
    path: str = ""           # SpCoDataset folder; "" = $SPCOA_DATA/SpCoDataset/SIGVerseV2
    units: str = ""          # unit of its positions files: "m" | "cm"; "" = the layout's own
    lattices: str = ""       # a folder of the dataset's real lattices (one per utterance, in its
                             # order: NNN.txt / NNN.fst, fstlist.txt): the methods segment these
                             # instead of the simulated recognizer's; "" = simulated
    lattice_format: str = "auto"  # "auto" | "txt" (OpenFST text) | "fst" (OpenFST binary)


@dataclass(frozen=True)
class Teaching:
    positions: str = "smoother"  # x_{T_o}: "smoother" (MCL + fixed lag), "dataset" (the
                                 # dataset's positions file), "true" (x* at the teaching steps)


@dataclass(frozen=True)
class Speech:
    noise: float = 1.0       # recognizer error rates scaled by this (1 = Julius-like)
    methods: tuple = METHODS
    iterations: int = 100    # segmentation sweeps (lattice, nbest1)
    type_moves: int = TYPE_MOVES  # type-based split/merge moves after each sweep (0: none)
    syllable_features: bool = True  # lattice / nbest1 words with each utterance's syllables
                                    # counted beside them (as spcoa learn does)


_SPEC = ModelSpec()


@dataclass(frozen=True)
class Gibbs:
    """[gibbs]: the models run, the chains, and the model's settings (their defaults those of
    :class:`~spcoa_jax.concepts.fit.ModelSpec` and :class:`~spcoa_jax.concepts.hyper.Hyper`,
    read from there: one default for the library and the commands)."""

    models: tuple = ("spcoa", "dpm")
    chains: int = 16
    iterations: int = 100
    anneal: int = 0
    select: str = "joint"    # chain selection: "joint" | "likelihood" | "mi"
    sampler: str = _SPEC.sampler  # C_t: "collapsed" (W, φ, π integrated out) | "blocked"
    words: str = _SPEC.words  # word model: "templates" (concept or background word per
                             # token, the background a mixture of sentence templates) |
                             # "switch" (one background) | "mi" (weighted by mutual
                             # information with place) | "all" (the paper's)
    hyper_prior: bool = True  # β0, V0 (and β_bg: templates) on hyper-priors (hyperprior.py)
    split_merge: int = _SPEC.split_merge  # split-merge proposals of whole concepts a sweep
    switch_start: str = _SPEC.switch_start  # the chains' start: "coin" | "background" |
                             # "mixed" | "rare" (half the chains from the rarest words)
    L: int = _SPEC.hyper.L
    K: int = _SPEC.hyper.K
    alpha: float = _SPEC.hyper.alpha
    gamma: float = _SPEC.hyper.gamma
    beta0: float = _SPEC.hyper.beta0
    kappa0: float = _SPEC.hyper.kappa0
    V0: float = _SPEC.hyper.V0[0][0]  # V0 = diag(V0, V0) m² (the paper's 1000 cm²)
    nu0: float = _SPEC.hyper.nu0
    G: int = _SPEC.hyper.G   # sentence templates of words = "templates" (weak limit)
    eta: float = _SPEC.hyper.eta  # their proportions ρ ~ Dir(η/G)


_ONLINE = OnlineSettings()


@dataclass(frozen=True)
class Learning:
    """[learning]: how the spcoa model learns. ``online``: one teaching event at a time through
    the particle filter of :mod:`~spcoa_jax.concepts.online` (its settings below; lattice and
    nbest1 words segmented online too, :mod:`~spcoa_jax.speech.online_segment`) instead of
    [gibbs]'s batch sampler; the baselines (spcoa_paper, dpm) stay batch."""

    online: bool = False
    particles: int = _ONLINE.particles
    lag: int = _ONLINE.lag              # the last events (and utterances) a step revisits
    sweeps: int = _ONLINE.sweeps        # Gibbs sweeps over the lag a step
    segment_sweeps: int = _ONLINE.segment_sweeps  # the segmenter's sweeps over the lag a step
    syllable_features: bool = False  # speech.syllable_features online: off, they merge places


@dataclass(frozen=True)
class MCL:
    particles: int = 1000
    lag: int = 100           # fixed-lag smoother lag for the teaching positions
    resampler: str = "systematic"
    ess_threshold: float = 0.5
    global_start: bool = True    # the test run starts uniform over free space (§V-E)
    max_vocab: int = 512     # words of Θ padded to this so every run has one shape
    concept_proposal: float = 0.0  # > 0: at an utterance also draw up to this fraction of the
                             # particles from p(x | O_t, Θ) (beyond Algorithm 2; see
                             # localize/concept_mcl.py); 0: the paper's reweighting only
    speech_likelihood: str = "conditional"  # the weight of a heard name: p(O_t | x, Θ)
                             # ("conditional") or eq. 23 as printed, p(O_t, x | Θ) ("joint");
                             # see concepts/likelihood.py
    speech_epsilon: float = CONCEPT_MCL.speech.epsilon  # P(a heard name is misrecognized and
                             # says nothing of the place): weight (1 - ε) p(O_t | x, Θ) + ε p(O_t | Θ);
                             # < 1 (the preset spcoa_jax/presets/concept_mcl.toml)


STRESS_MODELS = ("spcoa_paper", "switch", "templates", "dpm", "kmeans")
"""The columns of the stress table (experiments/stress.py): the paper's model as printed, the
switch word model (the default before 2026-12-25), the template model (the default since), the
words-only DPM with the default word model, and k-means on the positions at the true k."""


@dataclass(frozen=True)
class Stress:
    datasets: tuple = ()     # non-empty: run the stress protocol (experiments/stress.py) on
                             # these SpCoDataset folders (names under $SPCOA_DATA/SpCoDataset,
                             # or paths) and built-in worlds ("room", "floor")
    points: tuple = ("sigma=0", "sigma=1", "sigma=2", "sigma=3", "two_spots=5", "per_place=2")
    models: tuple = STRESS_MODELS
    seeds: int = 2
    first_seed: int = 0


@dataclass(frozen=True)
class Distributed:
    num_processes: int = 1   # > 1: jax.distributed.initialize (see experiments/__init__.py)
    coordinator: str = ""    # host:port of process 0
    process_id: int = -1     # -1: from the environment (e.g. SLURM)


@dataclass(frozen=True)
class Config:
    experiment: Experiment = field(default_factory=Experiment)
    world: World = field(default_factory=World)
    dataset: Dataset = field(default_factory=Dataset)
    teaching: Teaching = field(default_factory=Teaching)
    speech: Speech = field(default_factory=Speech)
    gibbs: Gibbs = field(default_factory=Gibbs)
    learning: Learning = field(default_factory=Learning)
    mcl: MCL = field(default_factory=MCL)
    distributed: Distributed = field(default_factory=Distributed)
    stress: Stress = field(default_factory=Stress)
    sweep: tuple = ()        # ((dotted key, (values...)), ...)


_CHOICES = {
    "world.source": SOURCES, "teaching.positions": POSITIONS, "dataset.units": ("", "m", "cm"),
    "dataset.lattice_format": FORMATS,
    "speech.methods": METHODS, "gibbs.models": MODELS, "stress.models": STRESS_MODELS,
    "gibbs.select": SELECTIONS,
    "gibbs.sampler": SAMPLERS, "gibbs.words": WORD_MODES,
    "gibbs.switch_start": SWITCH_STARTS,
    "mcl.resampler": ("systematic", "stratified", "multinomial", "residual"),
    "mcl.speech_likelihood": ("conditional", "joint"),
}
_POSITIVE = {"experiment.trials", "experiment.batch", "experiment.workers", "speech.iterations",
             "gibbs.chains", "gibbs.iterations", "gibbs.L", "gibbs.K", "mcl.particles",
             "mcl.max_vocab", "distributed.num_processes", "stress.seeds", "gibbs.alpha", "gibbs.gamma",
             "gibbs.beta0", "gibbs.kappa0", "gibbs.V0", "gibbs.nu0", "gibbs.G",
             "gibbs.eta", "learning.particles"}
_NON_NEGATIVE = {"experiment.first_trial", "stress.first_seed", "speech.noise", "speech.type_moves", "gibbs.anneal",
                 "gibbs.split_merge", "learning.lag", "learning.sweeps",
                 "learning.segment_sweeps", "mcl.lag", "mcl.ess_threshold", "mcl.concept_proposal", "mcl.speech_epsilon"}
_BELOW_ONE = {"mcl.speech_epsilon"}
_MAY_BE_EMPTY = {"stress.datasets"}   # empty: no stress protocol (the config's other runs)


_SECTIONS = {"experiment": Experiment, "world": World, "dataset": Dataset, "teaching": Teaching,
             "speech": Speech, "gibbs": Gibbs, "learning": Learning, "mcl": MCL, "distributed": Distributed,
             "stress": Stress}


def _check_value(dotted: str, value: Any, default: Any, where) -> Any:
    """``value`` converted to the type of ``default``, or SpcoaError naming the key."""
    expected = type(default)
    if expected is tuple:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise SpcoaError(f"expected a list of strings, got {value!r}", path=where, key=dotted)
        value = tuple(value)
        choices = _CHOICES.get(dotted)
        bad = [v for v in value if choices and v not in choices]
        empty = not value and dotted not in _MAY_BE_EMPTY
        if bad or empty or len(set(value)) != len(value):
            among = f" from {list(choices)}" if choices else ""
            raise SpcoaError(f"expected distinct values{among}, got {list(value)}",
                             path=where, key=dotted)
        return value
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not expected:
        raise SpcoaError(f"expected {expected.__name__}, got {type(value).__name__} {value!r}",
                         path=where, key=dotted)
    if dotted in _CHOICES and value not in _CHOICES[dotted]:
        raise SpcoaError(f"expected one of {list(_CHOICES[dotted])}, got {value!r}",
                         path=where, key=dotted)
    if dotted in _POSITIVE and value <= 0:
        raise SpcoaError(f"expected a value > 0, got {value!r}", path=where, key=dotted)
    if dotted in _NON_NEGATIVE and value < 0:
        raise SpcoaError(f"expected a value >= 0, got {value!r}", path=where, key=dotted)
    if dotted in _BELOW_ONE and value >= 1:
        raise SpcoaError(f"expected a value < 1, got {value!r}", path=where, key=dotted)
    return value


def _default_of(dotted: str, where):
    section, _, key = dotted.partition(".")
    if section not in _SECTIONS or not key:
        raise SpcoaError(f"unknown key; expected section.key with a section from "
                         f"{sorted(_SECTIONS)}", path=where, key=dotted)
    defaults = _SECTIONS[section]()
    if key not in {f.name for f in dataclasses.fields(defaults)}:
        raise SpcoaError(f"unknown key; [{section}] has "
                         f"{[f.name for f in dataclasses.fields(defaults)]}", path=where, key=dotted)
    return getattr(defaults, key)


def from_dict(raw: dict, where=None) -> Config:
    """A Config from a nested dict (a parsed TOML file), checking every key and type."""
    sections = {}
    for name, table in raw.items():
        if name == "sweep":
            continue
        if name not in _SECTIONS:
            raise SpcoaError(f"unknown section; expected one of {sorted(_SECTIONS) + ['sweep']}",
                             path=where, key=name)
        if not isinstance(table, dict):
            raise SpcoaError("expected a table", path=where, key=name)
        values = {k: _check_value(f"{name}.{k}", v, _default_of(f"{name}.{k}", where), where)
                  for k, v in table.items()}
        sections[name] = _SECTIONS[name](**values)
    sweep = raw.get("sweep", {})
    if not isinstance(sweep, dict):
        raise SpcoaError("expected a table of dotted keys to lists of values", path=where,
                         key="sweep")
    points = []
    for dotted, values in _flatten(sweep):
        default = _default_of(dotted, where)
        if not isinstance(values, list) or not values:
            raise SpcoaError("expected a non-empty list of values to sweep", path=where,
                             key=f"sweep.{dotted}")
        points.append((dotted, tuple(_check_value(dotted, v, default, where) for v in values)))
    config = Config(**sections, sweep=tuple(points))
    return _check_together(config, where)


def _flatten(table: dict, prefix: str = ""):
    for k, v in table.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _check_together(config: Config, where) -> Config:
    """What one key cannot say alone: the keys that need others, the folders that must exist."""
    if config.world.source != "dataset":
        if config.teaching.positions == "dataset":
            raise SpcoaError("'dataset' positions need world.source = \"dataset\"", path=where,
                             key="teaching.positions")
        if config.dataset.lattices:
            raise SpcoaError("a dataset's lattices need world.source = \"dataset\"",
                             path=where, key="dataset.lattices")
        return config
    path = dataset_folder(config)
    if not path.is_dir():
        raise SpcoaError(f"the dataset folder {path} does not exist (give it with "
                         f"--set dataset.path=... or SPCOA_DATA)", path=where, key="dataset.path")
    if config.dataset.lattices and not Path(config.dataset.lattices).is_dir():
        raise SpcoaError(f"the lattice folder {config.dataset.lattices} does not exist",
                         path=where, key="dataset.lattices")
    return config


def parse_override(text: str) -> tuple[str, Any]:
    """``section.key=value`` → (dotted key, value parsed as TOML, else the raw string)."""
    dotted, sep, value = text.partition("=")
    if not sep or not dotted.strip():
        raise SpcoaError(f"expected section.key=value, got {text!r}", path="--set")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value
    return dotted.strip(), parsed


def load_config(path, overrides: list[str] = ()) -> Config:
    """Read ``path`` (TOML), apply ``--set`` overrides (each checked like a file key)."""
    path = Path(path)
    config = from_dict(read_toml(path, "config"), path)
    for text in overrides:
        dotted, value = parse_override(text)
        config = with_value(config, dotted, value, where="--set")
    return config


def with_value(config: Config, dotted: str, value, where=None) -> Config:
    """The config with one dotted key replaced (type-checked)."""
    checked = _check_value(dotted, value, _default_of(dotted, where), where)
    section, _, key = dotted.partition(".")
    updated = dataclasses.replace(getattr(config, section), **{key: checked})
    return _check_together(dataclasses.replace(config, **{section: updated}), where)


def to_dict(config: Config) -> dict:
    """The resolved config as a nested dict (JSON-ready: tuples become lists)."""
    out = {}
    for name in _SECTIONS:
        out[name] = {k: list(v) if isinstance(v, tuple) else v
                     for k, v in dataclasses.asdict(getattr(config, name)).items()}
    if config.sweep:
        out["sweep"] = {k: list(v) for k, v in config.sweep}
    return out


def dataset_folder(config: Config) -> Path:
    """The dataset folder the config names (``dataset.path`` or the SIGVerseV2 default)."""
    return Path(config.dataset.path) if config.dataset.path else sigverse_v2()
