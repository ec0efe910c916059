"""Named presets: the tuned settings of localization per data source, as typed settings.

The values are data, in ``spcoa_jax/presets/<name>.toml`` (one line each on what it is and how
it was obtained; the tuning history is in docs/log.md). Each file is read once, when this module
is imported, and every key is checked: a missing, unknown or mistyped one raises
:class:`~spcoa_jax.errors.SpcoaError` naming the file and the key. The files are package data,
so they are found from any working directory and in any kind of install.
"""

from __future__ import annotations

import typing
from pathlib import Path
from typing import NamedTuple

from spcoa_jax.errors import SpcoaError
from spcoa_jax.tomlfile import read_toml

PRESETS = Path(__file__).resolve().parents[1] / "presets"


class FieldSetting(NamedTuple):
    """The likelihood field's mixture weights and endpoint noise σ_hit (m)."""

    z_hit: float
    z_rand: float
    z_max: float
    sigma_hit: float


class BeamFan(NamedTuple):
    """A range sensor's beam fan: field of view and centre angle (degrees, first to last beam)
    and the sensor's forward offset from the robot's centre (m)."""

    fov_deg: float
    centre_deg: float
    offset_m: float


class MotionSetting(NamedTuple):
    """Odometry noise α1..α4 (Probabilistic Robotics table 5.6)."""

    alpha: tuple[float, ...]


class BeamSkipSetting(NamedTuple):
    """Beam skipping's thresholds (:func:`~spcoa_jax.robot.sensor.beam_skip`)."""

    skip_distance: float
    min_explained: float
    max_skipped: float


class RunSetting(NamedTuple):
    """What one kind of run changes: the factor on α and the scan's log-likelihood weight
    (:class:`~spcoa_jax.robot.sensor.Tempered`)."""

    noise_scale: float
    scan_weight: float


class ShortSetting(NamedTuple):
    """The likelihood field with short readings (:class:`~spcoa_jax.robot.sensor.ShortReadings`):
    its own field weights and the short component's ``ShortParams``."""

    z_short: float
    lambda_short: float
    range_bias: float
    likelihood_field: FieldSetting


class DistanceFilterSetting(NamedTuple):
    """The threshold on P(short | z_b, bel) of :class:`~spcoa_jax.robot.sensor.DistanceFilter`."""

    threshold: float


class StreamPreset(NamedTuple):
    """A recorded stream's settings (SIGVerseV2): the calibrated sensor and motion models, beam
    skipping, the two kinds of run (global localization, tracking from the known pose) and the
    two alternative sensor models."""

    likelihood_field: FieldSetting
    sensor: BeamFan
    motion: MotionSetting
    beam_skip: BeamSkipSetting
    global_localization: RunSetting
    tracking: RunSetting
    short_readings: ShortSetting
    distance_filter: DistanceFilterSetting


class ScanSetting(NamedTuple):
    """beam_stride: MCL weights every ``beam_stride``-th beam of a scan."""

    beam_stride: int


class WorldPreset(NamedTuple):
    """The built-in worlds' settings: the likelihood field and the beams it weights."""

    likelihood_field: FieldSetting
    scan: ScanSetting


class MapSetting(NamedTuple):
    """Occupancy mapping from known poses: cell size and how far a beam is traced (m)."""

    resolution: float
    trace_range: float


class BeamCount(NamedTuple):
    """beams: MCL weights at most this many beams of a scan, evenly strided."""

    beams: int


class CoarseSetting(NamedTuple):
    """Global localization's first phase (:class:`~spcoa_jax.robot.sensor.CoarseToFine`): the
    wide field's σ_hit (m) and scan weight, until the particles gather within ``radius`` (m)."""

    sigma_hit: float
    scan_weight: float
    radius: float


class BeamSetting(NamedTuple):
    """The beam model's mixture (Probabilistic Robotics table 6.1): weights, σ_hit (m) and the
    short readings' rate λ_short (1/m)."""

    z_hit: float
    z_short: float
    z_max: float
    z_rand: float
    sigma_hit: float
    lambda_short: float


class LogPreset(NamedTuple):
    """Real laser logs' settings (CARMEN, ROS bags): the map built from them, the sensor and
    motion models, the two kinds of run and global localization's coarse phase."""

    map: MapSetting
    likelihood_field: FieldSetting
    scan: BeamCount
    motion: MotionSetting
    tracking: RunSetting
    global_localization: RunSetting
    coarse: CoarseSetting
    beam: BeamSetting


class SpeechSetting(NamedTuple):
    """epsilon: the probability that a heard name is misrecognized and says nothing of the place
    (:func:`~spcoa_jax.concepts.likelihood.log_p_O_given_x`)."""

    epsilon: float


class ProposalSetting(NamedTuple):
    """lost: δ, the predicted belief's probability that the filter has lost the robot (then
    anywhere in free space), which the concept proposal's importance weights count with
    (:func:`~spcoa_jax.localize.concept_mcl.concept_proposal`)."""

    lost: float


class ConceptMCLPreset(NamedTuple):
    """Concept-aided MCL's defaults."""

    speech: SpeechSetting
    proposal: ProposalSetting


T = typing.TypeVar("T", bound=tuple)


def load_preset(name: str, kind: type[T], folder: Path = PRESETS) -> T:
    """The preset ``folder/<name>.toml`` as a ``kind`` (a NamedTuple of settings)."""
    path = folder / f"{name}.toml"
    return _typed(kind, read_toml(path, "preset"), path, "")


def _typed(kind, table, path: Path, prefix: str):
    """``table`` as a ``kind``: its keys exactly the fields, each value of the field's type."""
    if not isinstance(table, dict):
        raise SpcoaError(f"expected a table with the keys {list(kind._fields)}", path=path,
                         key=prefix.rstrip(".") or None)
    unknown, missing = set(table) - set(kind._fields), set(kind._fields) - set(table)
    if unknown or missing:
        raise SpcoaError(f"expected the keys {list(kind._fields)} (unknown {sorted(unknown)}, "
                         f"missing {sorted(missing)})", path=path, key=prefix.rstrip(".") or None)
    hints = typing.get_type_hints(kind)
    return kind(**{field: _value(hints[field], table[field], path, prefix + field)
                   for field in kind._fields})


def _value(hint, value, path: Path, key: str):
    if isinstance(hint, type) and issubclass(hint, tuple) and hasattr(hint, "_fields"):
        return _typed(hint, value, path, key + ".")
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise SpcoaError(f"expected an integer, got {value!r}", path=path, key=key)
    if typing.get_origin(hint) is tuple:
        if isinstance(value, list):
            return tuple(_value(float, v, path, key) for v in value)
        raise SpcoaError(f"expected a list of numbers, got {value!r}", path=path, key=key)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise SpcoaError(f"expected a number, got {value!r}", path=path, key=key)


SIGVERSE_V2 = load_preset("sigverse_v2", StreamPreset)
"""SIGVerseV2's stream (``data_problem``)."""
BUILTIN = load_preset("builtin", WorldPreset)
"""The built-in worlds (``trial_problem``)."""
LASER_LOG = load_preset("laser_log", LogPreset)
"""Real laser logs (``log_problem``, ``spcoa map``)."""
CONCEPT_MCL = load_preset("concept_mcl", ConceptMCLPreset)
"""Concept-aided MCL (``spcoa localize --concepts``)."""
