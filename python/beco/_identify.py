"""Modal identification of flight records and model updating: ``beco.identify``,
``beco.identify_free_decay`` and ``beco.update``, as ``beco identify`` and ``beco update``
run them. The native layer returns the command line's JSON; here it becomes numpy arrays
(``nan`` where the JSON has no number, ``-1`` where an index is absent)."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import warnings
from typing import Any, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _beco
from ._beco import Record

# --------------------------------------------------------------------------- helpers


def _floats(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def _ints(values) -> np.ndarray:
    return np.array([-1 if v is None else v for v in values], dtype=np.int64)


def _matrix(rows, width: int) -> np.ndarray:
    """Rows of numbers (``None`` → nan) as a ``len(rows) × width`` array."""
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = _floats(row)
    return out


def _is_one_record(records) -> bool:
    return isinstance(records, (str, bytes, os.PathLike, Record, np.ndarray))


def _records(records, model, sr, channels, event_time) -> list:
    """Paths (as str) and Records; arrays (accelerometer samples in g, samples ×
    channels, at ``sr`` Hz) become Records of the spec's sensors."""
    items = [records] if _is_one_record(records) else list(records)
    out = []
    for item in items:
        if isinstance(item, Record):
            out.append(item)
        elif isinstance(item, (str, bytes, os.PathLike)):
            out.append(os.fsdecode(item))
        else:
            out.append(_array_record(item, model, sr, channels, event_time))
    return out


def _array_record(samples, model, sr, channels, event_time) -> Record:
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim == 1:
        x = x.reshape(-1, 1)
    if x.ndim != 2:
        raise ValueError("an array record is samples × channels (accelerometers, g)")
    if sr is None or not (float(sr) > 0 and math.isfinite(float(sr))):
        raise ValueError(f"sr={sr!r}: an array record needs its sample rate, Hz")
    names = [s["name"] for s in model.sensors] if channels is None else list(channels)
    return Record.from_arrays(np.ascontiguousarray(x), 1.0 / float(sr), names,
                              event_time=event_time)


def _model(model, spec):
    from . import Model  # the package's Model (beco/__init__.py imports this module)

    if model is not None and spec is not None:
        raise ValueError("give model or spec, not both")
    given = model if model is not None else spec
    if given is None:
        raise ValueError("give the model (a beco.Model) or spec (a path to its TOML)")
    return given if isinstance(given, Model) else Model.from_toml(given)


def _pair(band) -> Tuple[float, float]:
    lo, hi = band
    return float(lo), float(hi)


# --------------------------------------------------------------------------- modes


class IdentifiedModes(NamedTuple):
    """Modes identified in a free decay, one entry per mode, by frequency."""

    frequency_hz: np.ndarray
    """Natural frequency ``|s|/2π``, Hz."""
    frequency_std_hz: np.ndarray
    """1σ of the frequency (maximum-likelihood refinement), Hz."""
    damping_ratio: np.ndarray
    """``−Re s/|s|``."""
    damping_ratio_std: np.ndarray
    amplitude: np.ndarray
    """modes × outputs: ``A`` of ``A e^{−ζωt} cos(ω_d t + φ)`` at the window's first
    sample, in the output's unit (rad/s² for a joint's angular acceleration)."""
    amplitude_std: np.ndarray
    phase_rad: np.ndarray
    """modes × outputs: ``φ`` at the window's first sample, rad."""
    phase_std_rad: np.ndarray
    significance: np.ndarray
    """Amplitude over its σ, jointly over the outputs (Wald statistic)."""

    @classmethod
    def _from_json(cls, modes: list) -> "IdentifiedModes":
        width = max((len(m["amplitudes"]) for m in modes), default=0)

        def amp(key):
            return _matrix([[a[key] for a in m["amplitudes"]] for m in modes], width)

        return cls(
            _floats(m["frequency_hz"] for m in modes),
            _floats(m["frequency_std_hz"] for m in modes),
            _floats(m["damping_ratio"] for m in modes),
            _floats(m["damping_ratio_std"] for m in modes),
            amp("amplitude"),
            amp("amplitude_std"),
            amp("phase_rad"),
            amp("phase_std_rad"),
            _floats(m["significance"] for m in modes),
        )


class FreeDecay(NamedTuple):
    """What :func:`identify_free_decay` finds: the modes and how they were found."""

    modes: IdentifiedModes
    band_hz: Tuple[float, float]
    """The band the modes are reported in (its top limited by the sample rate), Hz."""
    decimation: int
    orders: np.ndarray
    """The realization's model orders (two states per mode)."""
    residual_rms: np.ndarray
    """RMS of each output's residual after the fit."""
    rejected: List[dict]
    """Stable candidates not reported: frequency_hz, damping_ratio, significance, reason."""
    raw: dict
    """Everything, as the library serializes it (the stabilization diagram included)."""


def identify_free_decay(
    signal,
    sr: float,
    *,
    band: Tuple[float, float] = (0.0, math.inf),
    max_order: int = 80,
    min_significance: float = 5.0,
) -> FreeDecay:
    """The modes of a free decay: frequencies, damping ratios and amplitudes, each with
    its standard deviation (no model; the method of ``beco identify``).

    ``signal``: a vector, or samples × outputs, sampled at ``sr`` Hz from the first
    sample of the free response; each output may carry a constant (fitted, not
    reported). ``band``: modes are reported in (lo, hi) Hz; the top sets the
    decimation (default: up to 0.35 of the sample rate). ``max_order``: the largest
    model order of the realization; ``min_significance``: the smallest amplitude over
    its σ of a reported mode. Raises :class:`SignalError` for a signal that cannot be
    identified (too short, not finite).
    """
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim == 1:
        x = x.reshape(-1, 1)
    if x.ndim != 2:
        raise ValueError(f"signal has {x.ndim} dimensions; give a vector or samples × outputs")
    raw = json.loads(_beco.identify_free_decay(
        np.ascontiguousarray(x), float(sr), _pair(band), int(max_order),
        float(min_significance),
    ))
    return FreeDecay(
        IdentifiedModes._from_json(raw["modes"]),
        tuple(raw["band_hz"]),
        raw["decimation"],
        np.array(raw["orders"], dtype=np.int64),
        _floats(raw["residual_rms"]),
        raw["rejected"],
        raw,
    )


class Pairing(NamedTuple):
    """Each identified mode's model mode (aligned with :class:`IdentifiedModes`)."""

    elastic_index: np.ndarray
    """1-based elastic mode of the model it pairs with; −1: not in the model."""
    model_frequency_hz: np.ndarray
    model_damping_ratio: np.ndarray
    model_amplitude: np.ndarray
    """The amplitude the model predicts at the first output, window start."""
    delta_frequency_pct: np.ndarray
    """``100 (f_identified − f_model)/f_model``."""
    delta_damping: np.ndarray
    """``ζ_identified − ζ_model``."""
    unresolved_hz: List[List[float]]
    """Other model modes inside the mode's half-power band the record does not
    separate from it, Hz."""


class ModelModesNotShown(NamedTuple):
    """The model's modes in the band the record does not show, and why."""

    elastic_index: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    amplitude: np.ndarray
    """Predicted amplitude at the first output, window start."""
    reason: List[str]
    """``'invisible'`` (predicted below what the record can show), ``'unresolved'``
    (merged with a paired neighbour) or ``'missing'`` (it should show)."""


class RecordIdentification:
    """One record's identified modes against the model's (``beco identify`` of it).

    ``modes`` (:class:`IdentifiedModes`) and ``pairing`` (:class:`Pairing`) have one
    entry per identified mode; ``not_shown`` (:class:`ModelModesNotShown`) lists the
    model modes without a partner. ``raw`` is the record's entry of ``beco identify
    --format json`` (with ``comparisons``, the rows of its table, added).
    """

    def __init__(self, raw: dict):
        self.raw = raw
        self.record: str = raw["record"]
        """The flight's name, or the file's stem."""
        self.path: str = raw["path"]
        self.outputs: List[str] = raw["outputs"]
        self.window_s: Tuple[float, float] = tuple(raw["window_s"])
        """The free-response window, s from the record's first sample."""
        self.window: dict = raw["window"]
        """How it was found: ``{'source': 'given'}`` or ``{'source': 'detected',
        'onset_s': ..., 'settled_s': ...}``."""
        identification = raw["identification"]
        self.modes = IdentifiedModes._from_json(identification["modes"])
        self.band_hz: Tuple[float, float] = tuple(identification["band_hz"])
        self.decimation: int = identification["decimation"]
        self.torque_after_forcing: dict = raw["torque_after_forcing"]
        """rms_in_lb, std_in_lb (rms_n_m, std_n_m for an SI spec), ratio (about 1
        when the model explains the free response) and lines_hz."""
        self.disagreements: List[dict] = raw["disagreements"]
        self.warnings: List[str] = raw["warnings"]
        rows = raw["comparisons"]
        identified = [r for r in rows if r["frequency_hz"] is not None]
        absent = [r for r in rows if r["frequency_hz"] is None]
        self.pairing = Pairing(
            _ints(r["elastic_index"] for r in identified),
            _floats(r["model_frequency_hz"] for r in identified),
            _floats(r["model_damping_ratio"] for r in identified),
            _floats(r["model_amplitude"] for r in identified),
            _floats(r["delta_frequency_pct"] for r in identified),
            _floats(r["delta_damping"] for r in identified),
            [list(r["unresolved_hz"]) for r in identified],
        )
        self.not_shown = ModelModesNotShown(
            _ints(r["elastic_index"] for r in absent),
            _floats(r["model_frequency_hz"] for r in absent),
            _floats(r["model_damping_ratio"] for r in absent),
            _floats(r["model_amplitude"] for r in absent),
            [r["status"] for r in absent],
        )

    @property
    def unpaired(self) -> np.ndarray:
        """Indices of the identified modes the model has no mode for."""
        return np.flatnonzero(self.pairing.elastic_index < 0)

    def to_json(self) -> dict:
        """The record's entry of ``beco identify --format json``."""
        return {k: v for k, v in self.raw.items() if k != "comparisons"}

    def __repr__(self) -> str:
        return (f"RecordIdentification({self.record!r}, {len(self.modes.frequency_hz)} modes, "
                f"{int(np.sum(self.pairing.elastic_index >= 0))} paired)")


class PooledModes(NamedTuple):
    """Modes pooled over records (weighted mean; σ inflated by √(χ²/dof) when the
    records disagree; spread: the standard deviation between records)."""

    elastic_index: np.ndarray
    """1-based elastic mode of the model; −1 for modes the model lacks."""
    model_frequency_hz: np.ndarray
    model_damping_ratio: np.ndarray
    frequency_hz: np.ndarray
    frequency_std_hz: np.ndarray
    frequency_spread_hz: np.ndarray
    damping_ratio: np.ndarray
    damping_ratio_std: np.ndarray
    damping_spread: np.ndarray
    records: List[List[Tuple[int, int]]]
    """(record, mode) indices of the records showing each mode."""

    @classmethod
    def _from_json(cls, pooled: list) -> "PooledModes":
        return cls(
            _ints(m["elastic_index"] for m in pooled),
            _floats(m["model_frequency_hz"] for m in pooled),
            _floats(m["model_damping_ratio"] for m in pooled),
            _floats(m["frequency"]["value"] for m in pooled),
            _floats(m["frequency"]["std"] for m in pooled),
            _floats(m["frequency"]["spread"] for m in pooled),
            _floats(m["damping"]["value"] for m in pooled),
            _floats(m["damping"]["std"] for m in pooled),
            _floats(m["damping"]["spread"] for m in pooled),
            [[tuple(r) for r in m["records"]] for m in pooled],
        )


class Identification(NamedTuple):
    """What :func:`identify` finds in the records: each record's modes against the
    model's, the modes pooled over them, and the records that failed."""

    records: List[RecordIdentification]
    pooled: PooledModes
    failed: List[Tuple[str, Exception]]
    """Records that could not be identified (when several were given), with the
    exception each raised."""
    raw_pooled: list
    native: Any = None
    """The library's identifications of ``records`` (with each record's hash): what
    :func:`update` takes as ``modes``, so that the records are not identified again."""

    def to_json(self) -> dict:
        """What ``beco identify --format json`` prints for the same records."""
        return {
            "records": [r.to_json() for r in self.records],
            "pooled": self.raw_pooled,
            "failed": [{"path": p, "error": str(e)} for p, e in self.failed],
        }


def identify(
    records,
    model=None,
    *,
    spec=None,
    sr: Optional[float] = None,
    channels: Optional[Sequence[str]] = None,
    event_time: Optional[float] = None,
    window: Optional[Tuple[float, float]] = None,
    band: Tuple[float, float] = (0.0, 200.0),
    per_channel: bool = False,
    max_order: int = 80,
    min_significance: float = 5.0,
    input: str = "gimbal_block",
    full_scale: Optional[float] = None,
) -> Identification:
    """The modes each record's free response shows, paired with the model's, as
    ``beco identify RECORD... --spec SPEC`` finds them.

    ``records``: one record or a list: paths (.mcap, .csv, .wav, .uff), :class:`Record`
    objects, or arrays of accelerometer samples in g (samples × channels, at ``sr`` Hz;
    the columns named ``channels``, default the spec's sensors in order, the event at
    ``event_time`` s if known). ``model``: a :class:`Model`, or ``spec``: the path to
    its TOML. The torque is recovered first (at ``input``) to find the end of the
    forcing; the free-response ``window`` (start, end) s from the record's first sample
    may be given instead. Modes are reported in ``band`` Hz; ``per_channel`` identifies
    each sensor alone; ``max_order``, ``min_significance``: as ``identify_free_decay``;
    ``channels`` and ``full_scale`` also name and scale WAV channels read from files.

    One record that cannot be identified raises (:class:`FlightError`,
    :class:`PipelineError`, ... with the command line's message); of several, the
    others are identified, the failures listed in ``failed`` and warned of, and an
    error is raised only when none could be.
    """
    m = _model(model, spec)
    items = _records(records, m, sr, channels, event_time)
    if not items:
        raise ValueError("no records given")
    rows, pooled, native = _beco.identify(
        items, m._native, str(input), None if window is None else _pair(window),
        _pair(band), bool(per_channel), int(max_order), float(min_significance),
        None if channels is None else [str(c) for c in channels], full_scale,
    )
    done = [RecordIdentification(json.loads(text)) for _, text, _ in rows if text is not None]
    failed = [(name, error) for name, _, error in rows if error is not None]
    if failed and (len(rows) == 1 or not done):
        raise failed[0][1]
    for name, error in failed:
        warnings.warn(f"beco.identify: {error}", stacklevel=2)
    raw_pooled = json.loads(pooled)
    return Identification(done, PooledModes._from_json(raw_pooled), failed, raw_pooled, native)


# --------------------------------------------------------------------------- update


class Parameters(NamedTuple):
    """The updated parameters (log-normal: θ = ln(after/before)), one entry each."""

    name: List[str]
    """``'k 44-45'``, ``'I 45'``, ``'zeta (all modes)'``, ``'zeta mode 1'``, ..."""
    unit: List[str]
    before: np.ndarray
    """The spec's value, in the spec's unit."""
    after: np.ndarray
    change_pct: np.ndarray
    """``100 (after/before − 1)``."""
    theta: np.ndarray
    prior_sigma_pct: np.ndarray
    posterior_sigma_pct: np.ndarray
    """Posterior 1σ of θ, percent."""
    seen: np.ndarray
    """Whether the data narrow the prior (posterior σ below 0.9 of the prior σ)."""
    at_bound: np.ndarray


class Identifiability(NamedTuple):
    """What the data can determine."""

    scaled_singular_values: np.ndarray
    """Of the prior-scaled sensitivity, descending; above 1 the data know that
    combination better than the prior."""
    data_rank: int
    condition_number: float
    unseen: List[str]
    """Parameters the data cannot see (they stay near the spec's values)."""


class Matches(NamedTuple):
    """Each measured mode against the model before and after the update."""

    source: List[str]
    elastic_mode_before: np.ndarray
    elastic_mode_after: np.ndarray
    measured_hz: np.ndarray
    measured_std_hz: np.ndarray
    before_hz: np.ndarray
    after_hz: np.ndarray
    measured_zeta: np.ndarray
    measured_zeta_std: np.ndarray
    before_zeta: np.ndarray
    after_zeta: np.ndarray
    shape_overlap: np.ndarray


def _columns(cls, rows: list, kinds: Mapping[str, Any]):
    def column(field):
        kind = kinds.get(field, _floats)
        values = [r[field] for r in rows]
        return list(values) if kind is list else kind(values)

    return cls(*(column(f) for f in cls._fields))


class Update:
    """A model updated to measured or identified modes (``beco update``).

    ``parameters``, ``identifiability``, ``matches`` and the χ² are the update's;
    ``spec_text`` is the updated spec (the original's text with the new values, the
    measured modes as ``[reference]``, the provenance and posterior as ``[update]``),
    :meth:`model` loads it. From records: ``flights`` (each record's identification),
    ``pooled`` (the modes pooled over them) and ``targets`` (what the update matched).
    ``left_out`` says which modes were not used, and why.
    """

    def __init__(self, raw: dict, spec_text: str, origin: str):
        self.raw = raw
        self.spec_text = spec_text
        self._origin = origin
        self.parameters = _columns(Parameters, raw["parameters"], {
            "name": list, "unit": list, "seen": lambda v: np.array(v, dtype=bool),
            "at_bound": lambda v: np.array(v, dtype=bool),
        })
        self.correlation = _matrix(raw["correlation"], len(raw["parameters"]))
        i = raw["identifiability"]
        self.identifiability = Identifiability(
            _floats(i["scaled_singular_values"]), i["data_rank"],
            math.nan if i["condition_number"] is None else i["condition_number"], i["unseen"],
        )
        self.matches = _columns(Matches, raw["matches"], {
            "source": list, "elastic_mode_before": _ints, "elastic_mode_after": _ints,
        })
        self.chi2_before: float = raw["chi2_before"]
        self.chi2_after: float = raw["chi2_after"]
        self.data_count: int = raw["data_count"]
        self.variance_scale: float = raw["variance_scale"]
        self.iterations: int = raw["iterations"]
        self.converged: bool = raw["converged"]
        self.mode_map = _ints(raw["mode_map"])
        """For each elastic mode of the spec's model (``mode_map[e − 1]``), its elastic
        index in the updated model."""
        self.warnings: List[str] = raw["warnings"]
        self.merged: List[dict] = raw["merged"]
        """Poles that merge model modes, matched by the model's merged pole (an update
        from ``records`` only): source, elastic modes, measured and predicted before
        and after."""
        self.left_out: List[str] = raw["left_out"]
        self.targets: List[dict] = raw["targets"]
        self.flights = [RecordIdentification(f) for f in raw.get("flights", [])]
        self.pooled = PooledModes._from_json(raw.get("pooled", []))
        self.records: List[dict] = raw["records"]
        """What the update came from: path and SHA-256 of each record (or the table)."""

    def model(self):
        """The updated model (its spec text is :attr:`spec_text`)."""
        from . import Model

        return Model.from_spec(self.spec_text, self._origin)

    def to_json(self) -> dict:
        """What ``beco update --format json`` prints for the same inputs."""
        keys = ("parameters", "correlation", "identifiability", "matches", "chi2_before",
                "chi2_after", "data_count", "variance_scale", "iterations", "converged",
                "mode_map", "warnings", "merged")
        return {k: self.raw[k] for k in keys}

    def __repr__(self) -> str:
        names = ", ".join(
            f"{n} {c:+.2f} %" for n, c in zip(self.parameters.name, self.parameters.change_pct)
        )
        return f"beco.Update({names}; χ² {self.chi2_before:.1f} → {self.chi2_after:.1f})"


_MODE_COLUMNS = ("source", "mode", "frequency_hz", "frequency_std_hz", "damping_ratio",
                 "damping_std")


def _modes_table(modes) -> Tuple[str, str]:
    """(CSV text, origin) of a measured-mode table: a path, or rows of mappings."""
    if isinstance(modes, (str, bytes, os.PathLike)):
        path = os.fsdecode(modes)
        with open(path, encoding="utf-8") as f:
            return f.read(), path
    rows = list(modes)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(_MODE_COLUMNS)
    for row in rows:
        unknown = set(row) - set(_MODE_COLUMNS)
        if unknown:
            raise ValueError(f"measured mode {dict(row)!r}: unknown {sorted(unknown)}; "
                             f"columns are {', '.join(_MODE_COLUMNS)}")
        writer.writerow(["" if row.get(c) is None else row[c] for c in _MODE_COLUMNS])
    return out.getvalue(), "<modes>"


def _list(value) -> Optional[str]:
    if value is None:
        return None
    if isinstance(value, str):
        return value
    parts = []
    for v in value:
        parts.append("-".join(str(x) for x in v) if isinstance(v, (tuple, list)) else str(v))
    return ",".join(parts)


def update(
    spec,
    *,
    records=None,
    modes=None,
    vary: Union[str, Sequence, None] = None,
    vary_inertia: Union[str, Sequence, None] = None,
    damping: Optional[str] = None,
    prior_pct: Optional[float] = None,
    sr: Optional[float] = None,
    channels: Optional[Sequence[str]] = None,
    event_time: Optional[float] = None,
) -> Update:
    """The spec's stiffnesses, inertias and damping adjusted so that its modes match
    measured ones, as ``beco update SPEC --modes CSV`` or ``--records RECORD...`` does.

    ``spec``: a path to the spec or a :class:`Model`. Give one of ``modes`` (a
    measured-mode CSV table, or rows of mappings with its columns ``source``, ``mode``,
    ``frequency_hz``, ``frequency_std_hz``, ``damping_ratio``, ``damping_std``; only
    ``frequency_hz`` is required; or what :func:`identify` found with this spec, whose
    records are then not identified again) and ``records`` (as :func:`identify` takes
    them; their modes are identified with the spec as ``beco identify`` does with its
    defaults). Identified modes are pooled over the records, the spread between records
    taken as the measurement's σ; an :class:`Identification` made with another model is
    refused (:class:`PipelineError`). With ``records`` the update runs in two passes, as
    the command does: the records are identified again in the windows the first
    update's model detects, and the model updated from those. With ``modes`` from
    :func:`identify` it is one pass, against the identifications as given (in the
    windows the spec's own model detects, and without the forcing a pole that merges
    model modes needs: such a pole is left out, where ``records`` matches it by the
    model's merged pole), so the two do not give the same parameters: on four 30 dB
    flights of the perturbed Ranger they agree within twice the one pass's posterior σ
    (``python/tests/test_identify.py``), not exactly.
    ``vary``: springs ``'44-45,43-44'`` (or a list of ``'A-B'`` or ``(A, B)``);
    ``vary_inertia``: joints ``'45,46'`` (or a list); without either, what the spec's
    ``[uncertainty]`` lists. ``damping``: ``'uniform'``, ``'per-mode'`` or ``'none'``
    (default: as the spec's ``[uncertainty]`` says). ``prior_pct``: prior 1σ, %, of
    varied parameters the spec's ``[uncertainty]`` does not list.

    A record that cannot be identified raises, as the command does.
    """
    from . import Model

    m = spec if isinstance(spec, Model) else Model.from_toml(spec)
    if (records is None) == (modes is None):
        raise ValueError("give one of records (flight records) and modes (a measured-mode table)")
    identified = modes.native if isinstance(modes, Identification) else None
    table = _modes_table(modes) if modes is not None and identified is None else None
    items = _records(records, m, sr, channels, event_time) if records is not None else []
    text, spec_text = _beco.update(
        m._native, items, table, identified, _list(vary), _list(vary_inertia),
        damping, None if prior_pct is None else float(prior_pct),
    )
    return Update(json.loads(text), spec_text, f"{m._native.origin} (updated)")
