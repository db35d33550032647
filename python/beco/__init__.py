"""beco: launch-vehicle torsional dynamics and flight-data interpretation, from Python.

The Python face of the Rust library ``beco`` (NASA/JPL TM 33-277): free-free modes of
lumped torsional spring-mass models, frequency responses and exact modal transients,
flight records (MCAP, WAV, CSV), the regularized FFT deconvolution that recovers the
BECO torque, the modes records show against the model's (:func:`identify`), the model
updated to them (:func:`update`), and shock response spectra. numpy arrays in and out; the numerical work
runs with the GIL released.

Conventions are the library's: the memorandum's units unless a spec says otherwise
(in, lb·in² weight units with mass inertia = inertia/g, in·lb/rad, g = 386 in/s²);
mode shapes normalized to unit generalized mass, the largest component of each mode
positive, modes sorted by frequency with the rigid-body modes first at exactly 0 Hz;
torque histories linear between samples; the response from rest.

Errors of the library are raised as :class:`BecoError` subclasses that mirror its error
kinds (:class:`ModelError`, :class:`ModalError`, :class:`ResponseError`,
:class:`FlightError`, :class:`SignalError`, :class:`ShockError`,
:class:`PipelineError`), with the messages the command line prints. Bad Python
arguments (an unknown option, a wrongly shaped array) raise ``ValueError``.
"""

from __future__ import annotations

from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from . import _beco
from ._beco import (
    BecoError,
    FlightError,
    ModalError,
    ModelError,
    PipelineError,
    Record,
    ResponseError,
    ShockError,
    SignalError,
)

__version__ = _beco.__version__

from ._identify import (
    FreeDecay,
    Identifiability,
    IdentifiedModes,
    Identification,
    Matches,
    ModelModesNotShown,
    Pairing,
    Parameters,
    PooledModes,
    RecordIdentification,
    Update,
    identify,
    identify_free_decay,
    update,
)

__all__ = [
    "BecoError",
    "Deconvolution",
    "FlightError",
    "FreeDecay",
    "Identifiability",
    "IdentifiedModes",
    "Identification",
    "Matches",
    "ModalError",
    "Model",
    "ModelError",
    "ModelModesNotShown",
    "Modes",
    "Pairing",
    "Parameters",
    "PipelineError",
    "PooledModes",
    "Record",
    "RecordIdentification",
    "ResponseError",
    "ShockError",
    "SignalError",
    "Update",
    "deconvolve",
    "identify",
    "identify_free_decay",
    "read_record",
    "srs",
    "update",
]

# --------------------------------------------------------------------------- SRS

_TYPES = {
    "absacc": "absacc",
    "absacce": "absacc",
    "pvel": "pvel",
    "pvelo": "pvel",
    "reldisp": "reldisp",
}
_PEAKS = {
    "maximax": "maximax",
    "abs": "maximax",
    "positive": "positive",
    "pos": "positive",
    "negative": "negative",
    "neg": "negative",
}
_TIMES = {"primary": "primary", "residual": "residual", "total": "total"}
_ICS = ("zero", "shift", "mshift", "rest")


def _choice(name: str, value: str, table, unsupported: str = "") -> str:
    if not isinstance(value, str) or value not in table:
        known = ", ".join(repr(k) for k in table)
        raise ValueError(f"{name}={value!r}: one of {known}{unsupported}")
    return table[value] if isinstance(table, dict) else value


def srs(
    sig,
    sr: float,
    freq,
    Q: float = 10.0,
    ic: str = "zero",
    stype: Optional[str] = None,
    peak: str = "maximax",
    ppc: float = 10.0,
    rolloff: str = "fft",
    eqsine: bool = False,
    time: Optional[str] = None,
    *,
    type: Optional[str] = None,
    residual: bool = True,
) -> np.ndarray:
    """Shock response spectrum of base-excited SDOF systems to base acceleration(s).

    The arguments are those of ``pyyeti.srs.srs(sig, sr, freq, Q, ic, stype, peak,
    ppc, rolloff, eqsine, time)`` in the same order and with the same meaning where
    the two coincide, so that a call of pyyeti's is a call of this one; beco's own
    names are the keywords ``type`` and ``residual``.

    Parameters
    ----------
    sig : 1-D or 2-D array_like
        Base acceleration; a vector, or a matrix with one signal per column.
    sr : float
        Sample rate, Hz.
    freq : 1-D array_like
        Natural frequencies, Hz (each positive).
    Q : float
        Dynamic amplification ``Q = 1/(2ζ)``, above 0.5 (default 10).
    ic : {'zero', 'shift', 'mshift', 'rest'}
        Initial conditions. ``'zero'`` (pyyeti's default): the system at rest one
        sample before the first, the input ramping from zero to ``sig[0]``.
        ``'shift'``: each signal shifted to start at zero. ``'mshift'``: each signal
        less its mean, then ``'zero'``. ``'rest'``: at rest *at* the first sample
        (the ``beco srs`` command's convention). pyyeti's ``'steady'`` is not
        supported.
    stype, type : {'absacc', 'pvel', 'reldisp'}
        Response: absolute acceleration, pseudo-velocity (ω × relative
        displacement), relative displacement. pyyeti's names ``'absacce'`` and
        ``'pvelo'`` are accepted; ``'relacce'``, ``'relvelo'`` and ``'pacce'`` are not
        computed. Give one of the two keywords (default absolute acceleration).
    peak : {'maximax', 'positive', 'negative'} or pyyeti's {'abs', 'pos', 'neg'}
        The larger magnitude of the two, the largest value, or the magnitude of the
        most negative value (beco reports 0 for a response that is never positive,
        respectively never negative, where pyyeti's ``'pos'``/``'neg'`` give the
        magnitude of the extreme of the other sign). ``'poss'``, ``'negs'``,
        ``'rms'`` and peak functions are not supported.
    ppc : float
        Fewest points per cycle at the highest frequency before the signal is
        upsampled (default 10; pyyeti's is 12).
    rolloff : {'fft', 'none'}
        How too few points per cycle are handled: ``'fft'`` upsamples by an integer
        factor by band-limited FFT interpolation of the zero-padded signal (not
        scipy's periodic ``resample`` that pyyeti's ``'fft'`` uses); ``'none'``
        refuses the signal (:class:`ShockError`) instead of pyyeti's silent loss.
        pyyeti's ``'lanczos'`` (its default), ``'prefilter'`` and ``'linear'`` are not
        supported.
    eqsine : bool
        Divide the spectrum by Q (the equivalent sine amplitude).
    time : {'primary', 'residual', 'total'}, optional
        Time frame, as pyyeti's; overrides ``residual``.
    residual : bool
        Include the residual spectrum (``time='total'``, the default) or not
        (``time='primary'``). beco's residual is the exact peak of the free vibration
        after the last sample (the input zero from then on); pyyeti's runs the filter
        on appended zeros, a ramp to zero over one step and sampled peaks, so the two
        differ by up to ``1 − cos(π·f/sr)`` and by the ramp.

    Returns
    -------
    ndarray
        ``(len(freq),)`` for a 1-D signal, ``(len(freq), nsignals)`` for a 2-D one.

    Notes
    -----
    With the defaults, ``beco.srs(sig, sr, freq, Q)`` differs from pyyeti's
    ``srs.srs(sig, sr, freq, Q)`` by the residual (pyyeti's default is
    ``time='primary'``) and the resampling; ``beco.srs(sig, sr, freq, Q,
    time='primary')`` equals pyyeti's ``srs.srs(sig, sr, freq, Q)`` to rounding
    whenever ``sr ≥ 12·max(freq)`` (neither resamples). The filter is the same
    ramp-invariant (Smallwood) discretization.
    """
    if stype is not None and type is not None and _TYPES.get(stype) != _TYPES.get(type):
        raise ValueError(f"stype={stype!r} and type={type!r} disagree: give one")
    kind = _choice(
        "type",
        type if type is not None else (stype if stype is not None else "absacc"),
        _TYPES,
        " ('relacce', 'relvelo', 'pacce' are not computed)",
    )
    which = _choice("peak", peak, _PEAKS, " (pyyeti's 'poss', 'negs', 'rms' are not supported)")
    interval = _choice("time", time, _TIMES) if time is not None else (
        "total" if residual else "primary"
    )
    ic = _choice("ic", ic, _ICS, " (pyyeti's 'steady' is not supported)")
    if rolloff is None:
        rolloff = "none"
    rolloff = _choice(
        "rolloff",
        rolloff,
        ("fft", "none"),
        " (pyyeti's 'lanczos', 'prefilter', 'linear' are not supported)",
    )
    x = np.asarray(sig, dtype=np.float64)
    if x.ndim not in (1, 2):
        raise ValueError(f"sig has {x.ndim} dimensions; give a vector or a matrix of columns")
    one = x.ndim == 1
    x2 = x.reshape(-1, 1) if one else x
    if ic == "shift":
        x2 = x2 - x2[:1, :]
    elif ic == "mshift":
        x2 = x2 - x2.mean(axis=0, keepdims=True)
    f = np.ascontiguousarray(np.atleast_1d(np.asarray(freq, dtype=np.float64)))
    if f.ndim != 1:
        raise ValueError("freq must be a vector of frequencies")
    positive, negative, _ = _beco.srs_peaks(
        np.asarray(x2),
        float(sr),
        f,
        float(Q),
        kind,
        interval,
        ic in ("zero", "mshift"),
        float(ppc),
        rolloff == "fft",
    )
    out = {
        "maximax": np.maximum(positive, negative),
        "positive": positive,
        "negative": negative,
    }[which]
    if eqsine:
        out = out / Q
    return out[:, 0] if one else out


# --------------------------------------------------------------------------- models


class Modes(NamedTuple):
    """Free-free modes: ``frequency_hz`` and ``shapes`` (joints × modes) first."""

    frequency_hz: np.ndarray
    """Natural frequency per mode, Hz (rigid-body modes exactly 0)."""
    shapes: np.ndarray
    """Mode shapes, one column per mode, one row per joint (``joint_ids``)."""
    joint_ids: np.ndarray
    omega2: np.ndarray
    """ω² per mode, rad²/s²."""
    generalized_mass: np.ndarray
    """``φᵀMφ`` per mode (1 to rounding)."""
    rigid_count: int
    """Number of rigid-body modes among these (one per connected part)."""


def _points(points) -> List[str]:
    if isinstance(points, (str, int, np.integer)):
        return [str(points)]
    return [str(p) for p in points]


class Model:
    """A validated torsional spring-mass model (a spec), with its modes computed once.

    Build one with :meth:`from_toml`, :meth:`from_spec` or :meth:`from_matrices`.
    Points are named by the spec's ``[points]`` names or by joint ids (int or str).
    """

    __slots__ = ("_native",)

    def __init__(self, native: "_beco.Model"):
        self._native = native

    @classmethod
    def from_toml(cls, path, *, allow_disconnected: bool = False) -> "Model":
        """Reads and validates a spec file (see the README's "Write a model spec")."""
        return cls(_beco.Model.from_toml(str(path), allow_disconnected=allow_disconnected))

    @classmethod
    def from_spec(cls, text: str, origin: str = "<string>", *,
                  allow_disconnected: bool = False) -> "Model":
        """Parses and validates spec text; ``origin`` names it in error messages."""
        return cls(_beco.Model.from_spec(text, origin, allow_disconnected=allow_disconnected))

    @classmethod
    def from_matrices(
        cls,
        K,
        M,
        *,
        ids: Optional[Sequence[int]] = None,
        stations: Optional[Sequence[float]] = None,
        zeta: float = 0.01,
        units: str = "in-lb",
        name: str = "from_matrices",
        points: Optional[Dict[str, int]] = None,
        allow_disconnected: bool = False,
    ) -> "Model":
        """A model from a free-free torsional stiffness matrix and a diagonal mass matrix.

        ``K`` (n × n) must be what springs between joints assemble to: symmetric, with
        off-diagonal entries ``−k ≤ 0`` (one spring of stiffness ``k`` per nonzero pair)
        and rows summing to zero (no spring to ground). ``M`` is the mass moment of
        inertia per joint: a vector or a diagonal matrix, in the consistent system
        (``units='in-lb'``: lb·in·s² and in·lb/rad; ``'si'``: kg·m² and N·m/rad).
        ``ids`` are the joint ids (default 1..n), ``stations`` their stations (default
        the index), ``zeta`` the modal damping of every elastic mode, ``points``
        names for joints. The springs and joints go through the same validation as a
        spec file.
        """
        k = np.asarray(K, dtype=np.float64)
        m = np.asarray(M, dtype=np.float64)
        if k.ndim != 2 or k.shape[0] != k.shape[1]:
            raise ValueError(f"K has shape {k.shape}; it must be square")
        n = k.shape[0]
        if m.ndim == 2:
            if m.shape != (n, n):
                raise ValueError(f"M has shape {m.shape}; K is {n} × {n}")
            off = m - np.diag(np.diag(m))
            if np.any(off != 0.0):
                i, j = np.argwhere(off != 0.0)[0]
                raise ValueError(
                    f"M[{i},{j}] = {m[i, j]!r}: a lumped model's mass matrix is diagonal"
                )
            m = np.diag(m)
        if m.shape != (n,):
            raise ValueError(f"M has {m.size} inertias; K is {n} × {n}")
        if not np.all(np.isfinite(m)) or np.any(m < 0):
            raise ValueError("M must be finite and not negative (0: a massless joint)")
        scale = np.max(np.abs(k)) if n else 0.0
        if not np.all(np.isfinite(k)) or scale == 0.0:
            raise ValueError("K must be finite and not zero")
        asym = np.max(np.abs(k - k.T))
        if asym > 1e-12 * scale:
            raise ValueError(f"K is not symmetric (largest |K − Kᵀ| = {asym:.3e})")
        rows = np.abs(k.sum(axis=1))
        if np.max(rows) > 1e-9 * scale:
            i = int(np.argmax(rows))
            raise ValueError(
                f"row {i} of K sums to {k[i].sum():.6e}, not 0: beco's models are "
                "free-free (springs between joints, none to ground)"
            )
        ids = list(range(1, n + 1)) if ids is None else [int(i) for i in ids]
        stations = list(range(n)) if stations is None else [float(s) for s in stations]
        if len(ids) != n or len(stations) != n:
            raise ValueError(f"ids and stations need {n} entries each")
        unit_table = {
            "in-lb": ('station = "in"', 'inertia = "lb*in*s^2"', 'stiffness = "in*lb/rad"'),
            "si": ('station = "m"', 'inertia = "kg*m^2"', 'stiffness = "N*m/rad"'),
        }
        if units not in unit_table:
            raise ValueError(f"units={units!r}: 'in-lb' or 'si'")
        lines = [f"name = {_toml_string(name)}", 'source = "beco.Model.from_matrices"', "joints = ["]
        for i in range(n):
            lines.append(
                f"  {{ id = {ids[i]}, station = {stations[i]!r}, inertia = {float(m[i])!r} }},"
            )
        lines.append("]")
        lines.append("springs = [")
        for i in range(n):
            for j in range(i + 1, n):
                if k[i, j] != 0.0:
                    lines.append(
                        f"  {{ between = [{ids[i]}, {ids[j]}], k = {float(-k[i, j])!r} }},"
                    )
        lines.append("]")
        if allow_disconnected:
            lines.append("allow_disconnected = true")
        lines.append("[units]")
        lines.extend(unit_table[units])
        lines.append("[damping]")
        lines.append(f"default_zeta = {float(zeta)!r}")
        if points:
            lines.append("[points]")
            lines.extend(f"{_toml_string(p)} = {int(j)}" for p, j in points.items())
        return cls.from_spec("\n".join(lines) + "\n", f"<from_matrices {name}>")

    @property
    def name(self) -> str:
        return self._native.name

    @property
    def joint_ids(self) -> np.ndarray:
        """Joint ids, in the row order of mode shapes."""
        return self._native.joint_ids

    @property
    def points(self) -> Dict[str, int]:
        """Named points: name → joint id."""
        return self._native.points

    @property
    def sensors(self) -> List[dict]:
        """The spec's sensors: name, kind (``accelerometer`` or ``strain``), topic,
        polarity; an accelerometer's joint, radius, ratio; a strain gauge's spring, gain,
        unit."""
        return self._native.sensors

    @property
    def mass_inertia(self) -> np.ndarray:
        """Mass moment of inertia per joint, consistent units (lb·in·s² or kg·m²)."""
        return self._native.mass_inertia

    @property
    def units(self) -> str:
        """The consistent unit system: ``'in-lb'`` or ``'si'``."""
        return self._native.units

    @property
    def spec_text(self) -> str:
        return self._native.spec_text

    def modes(self, count: Optional[int] = None) -> Modes:
        """The first ``count`` modes (all when None), rigid-body modes first."""
        d = self._native.modes(count)
        return Modes(
            d["frequency_hz"], d["shapes"], d["joint_ids"], d["omega2"],
            d["generalized_mass"], d["rigid_count"],
        )

    def frf(self, input, output, freq, *, quantity: str = "acceleration",
            zeta: Optional[float] = None) -> np.ndarray:
        """Complex frequency response to a unit torque at ``input``.

        ``output`` is a point, with ``quantity`` ``'angle'`` (rad per torque unit),
        ``'velocity'`` or ``'acceleration'``, or a spring ``'A-B'`` with
        ``quantity='torque'``. ``freq`` in Hz. The rigid-body term and the modal
        damping (the spec's, or ``zeta`` for every elastic mode) are included.
        """
        f = np.ascontiguousarray(np.atleast_1d(np.asarray(freq, dtype=np.float64)))
        return self._native.frf(str(input), str(output), f, quantity, zeta)

    def simulate(self, force, dt: float, inputs, outputs, *,
                 quantity: Union[str, Sequence[str]] = "acceleration",
                 zeta: Optional[float] = None, modes: Optional[int] = None) -> np.ndarray:
        """The exact modal transient from rest.

        ``force``: torque histories, samples × inputs (a vector for one input), every
        ``dt`` s, linear between samples, at the points ``inputs``. ``outputs``: points
        (or springs ``'A-B'`` for ``quantity='torque'``), ``quantity`` one for all or one
        per output. ``modes`` keeps the lowest N modes with a static correction.
        Returns samples × outputs (a vector for one output), the first row at t = 0.
        """
        f = np.asarray(force, dtype=np.float64)
        one_input = f.ndim == 1
        f2 = f.reshape(-1, 1) if one_input else f
        ins = _points(inputs)
        outs = _points(outputs)
        quantities = [quantity] * len(outs) if isinstance(quantity, str) else list(quantity)
        if f2.ndim != 2 or f2.shape[1] != len(ins):
            raise ValueError(f"force has shape {f.shape}; it needs one column per input ({len(ins)})")
        if len(quantities) != len(outs):
            raise ValueError(f"{len(quantities)} quantities for {len(outs)} outputs")
        values, _ = self._native.simulate(f2, float(dt), ins, outs, quantities, zeta, modes)
        single = isinstance(outputs, (str, int, np.integer))
        return values[:, 0] if single else values

    def joint_acceleration(self, record: Record, joint="adapter_accelerometers"):
        """``(time_s, rad/s²)``: the angular acceleration of ``joint`` from ``record``, the
        mean over the joint's spec sensors of ``polarity·ratio·g·a/radius``."""
        return record._joint_acceleration(self._native, str(joint))

    def __repr__(self) -> str:
        return f"beco.Model({self.name!r}, {len(self.joint_ids)} joints)"


def _toml_string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return f'"{escaped}"'


# --------------------------------------------------------------------------- records


def read_record(path, *, channels: Optional[Sequence[str]] = None,
                full_scale: Optional[float] = None, start_time: float = 0.0) -> Record:
    """Reads a flight record (.mcap, .wav, .csv, universal file .uff/.unv) and checks
    its channels.

    ``channels`` names WAV channels, or a universal file's time histories (in place of
    their ID line 1), in file order, as ``beco replay --channels`` does; ``full_scale`` (g) scales integer
    PCM and marks saturation; ``start_time`` (s) is the WAV start. The record's
    problems (gaps, NaN, duplicates, truncation) are in ``record.problems``; a
    truncated MCAP keeps what came before and has ``record.partial``. Use
    ``record.channel(name)`` for the samples with their times.
    """
    return _beco.read_record(
        str(path), list(channels) if channels is not None else None, full_scale, start_time
    )


class Deconvolution(NamedTuple):
    """The torque recovered from a record, with its band and diagnostics."""

    time_s: np.ndarray
    """Seconds from the record's first sample."""
    torque: np.ndarray
    """Recovered torque at the input joint (change from the record's start), in·lb (N·m in SI)."""
    torque_std: float
    """1σ of the torque from the noise through the regularized inverse."""
    band_hz: Tuple[float, float]
    """Frequency band the torque is recovered in, Hz."""
    measured: np.ndarray
    """The output joint's angular acceleration from the record, rad/s²."""
    predicted: np.ndarray
    """That acceleration re-predicted from the torque through the model, rad/s²."""
    diagnostics: dict
    """λ (relative to max |H|²) and its criterion, residual and noise RMS, weights,
    effective degrees of freedom, onset and its source, bias, end treatment, padded
    length, joints, warnings."""

    @property
    def torque_lo(self) -> np.ndarray:
        """torque − 1σ."""
        return self.torque - self.torque_std

    @property
    def torque_hi(self) -> np.ndarray:
        """torque + 1σ."""
        return self.torque + self.torque_std

    @property
    def warnings(self) -> List[str]:
        return self.diagnostics["warnings"]


def deconvolve(
    record_or_array,
    model: Model,
    *,
    dt: Optional[float] = None,
    channels: Optional[Sequence[str]] = None,
    event_time: Optional[float] = None,
    input: str = "gimbal_block",
    output: Union[str, Sequence[str]] = "adapter_accelerometers",
    lam: Union[str, float] = "gcv",
    band: Tuple[float, float] = (0.0, 200.0),
    end: str = "free-decay",
    per_channel: bool = False,
    onset_sigma: float = 6.0,
) -> Deconvolution:
    """Recovers the torque at ``input`` from a record, as ``beco deconvolve`` does.

    ``record_or_array``: a :class:`Record`, a path to one, or an array of
    accelerometer samples in g (samples × channels, or a vector for one channel)
    every ``dt`` s, its columns named ``channels`` (default: the spec's sensors of
    the ``output`` joint, in spec order) and the event at ``event_time`` s if known.
    ``output``: the instrumented joint (or several, by least squares);
    ``per_channel`` deconvolves each sensor through its own gain; ``lam``: ``'gcv'``,
    ``'lcurve'``, ``'discrepancy'``, ``'wiener'`` or λ relative to max |H|²;
    ``band``: Hz; ``end``: ``'free-decay'``, ``'level'`` or ``'taper'``.
    """
    record = _as_record(record_or_array, model, dt, channels, event_time, output)
    outs = _points(output)
    d = _beco.deconvolve(
        record, model._native, str(input), outs, str(lam), (float(band[0]), float(band[1])),
        end, per_channel, float(onset_sigma),
    )
    keys = ("time_s", "torque", "torque_std", "band_hz", "measured", "predicted")
    diagnostics = {k: v for k, v in d.items() if k not in keys}
    return Deconvolution(*(d[k] for k in keys), diagnostics)


def _as_record(data, model: Model, dt, channels, event_time, output) -> Record:
    if isinstance(data, Record):
        return data
    if isinstance(data, (str, bytes)) or hasattr(data, "__fspath__"):
        return read_record(data)
    samples = np.asarray(data, dtype=np.float64)
    if samples.ndim == 1:
        samples = samples.reshape(-1, 1)
    if samples.ndim != 2:
        raise ValueError("an array record is samples × channels")
    if dt is None:
        raise ValueError("an array record needs dt, the time step in s")
    if channels is None:
        joints = {model.points.get(p, None) or _int_or_none(p) for p in _points(output)}
        channels = [s["name"] for s in model.sensors if s.get("joint") in joints]
    channels = list(channels)
    return Record.from_arrays(np.asarray(samples), float(dt), channels, event_time=event_time)


def _int_or_none(text: str):
    try:
        return int(text)
    except ValueError:
        return None
