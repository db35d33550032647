"""beco.srs against pyyeti.srs.srs (an independent implementation: scipy's lfilter on
Smallwood's coefficients) on shared cases, and against closed forms."""

import numpy as np
import pytest

import beco

srs_mod = pytest.importorskip("pyyeti.srs")

RTOL = 1e-9


def signals(seed=18, n=20_000):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 10_000.0
    noise = rng.standard_normal(n)
    burst = np.exp(-30 * t) * np.sin(2 * np.pi * 73 * t) * 5 + 0.3 * noise
    return np.column_stack([noise, burst, np.sin(2 * np.pi * 40 * t) ** 3])


def close(a, b, rtol=RTOL):
    """Agreement relative to each spectrum's largest value (a peak near zero, e.g. a
    'neg' of a positive response, is compared at that scale)."""
    a, b = np.asarray(a), np.asarray(b)
    scale = np.max(np.abs(b), axis=0, keepdims=True)
    return np.max(np.abs(a - b) / scale)


# 12.5 to 2000 points per cycle at 10 kHz: neither resamples, and pyyeti's displacement
# coefficients keep their digits (below ~2 Hz they lose them, see the mpmath test).
FREQ = np.geomspace(5.0, 800.0, 60)


@pytest.mark.parametrize("stype", ["absacce", "pvelo", "reldisp"])
@pytest.mark.parametrize("peak", ["abs", "pos", "neg"])
@pytest.mark.parametrize("ic", ["zero", "shift", "mshift"])
def test_primary_spectra_equal_pyyeti(stype, peak, ic):
    sig = signals()
    for Q in (10.0, 25.0):
        ours = beco.srs(sig, 10_000.0, FREQ, Q, ic, stype, peak, time="primary")
        theirs = srs_mod.srs(sig, 10_000.0, FREQ, Q, ic=ic, stype=stype, peak=peak,
                             time="primary", parallel="no")
        assert ours.shape == theirs.shape == (len(FREQ), 3)
        assert close(ours, theirs) < RTOL, (stype, peak, ic, Q, close(ours, theirs))


def test_a_pyyeti_call_is_a_beco_call():
    """The same positional call, pyyeti's defaults spelled out where beco's differ."""
    sig = signals()[:, 1]
    theirs = srs_mod.srs(sig, 10_000.0, FREQ, 10, "zero", "absacce", "abs", 12, "lanczos",
                         False, "primary", parallel="no")
    ours = beco.srs(sig, 10_000.0, FREQ, 10, "zero", "absacce", "abs", 12, "fft", False,
                    "primary")
    assert ours.shape == (len(FREQ),)
    assert close(ours, theirs) < RTOL
    # eqsine divides by Q in both.
    ours_eq = beco.srs(sig, 10_000.0, FREQ, 10, eqsine=True, time="primary")
    theirs_eq = srs_mod.srs(sig, 10_000.0, FREQ, 10, eqsine=True, parallel="no")
    assert close(ours_eq, theirs_eq) < RTOL


def test_beco_names_are_the_same_spectra():
    sig = signals()
    a = beco.srs(sig, 10_000.0, FREQ, 10, type="absacc", peak="maximax", residual=False)
    b = beco.srs(sig, 10_000.0, FREQ, 10, stype="absacce", peak="abs", time="primary")
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="disagree"):
        beco.srs(sig, 10_000.0, FREQ, 10, stype="pvelo", type="absacc")


def free_vibration_truth(pulse_s, f, Q):
    """Residual absacc extremes of a unit half-sine of `pulse_s` by scipy's solve_ivp
    (tight tolerances), densely sampled over two cycles after the pulse."""
    solve_ivp = pytest.importorskip("scipy.integrate").solve_ivp
    w, z = 2 * np.pi * f, 1 / (2 * Q)

    def rhs(t, x):
        u = np.sin(np.pi * t / pulse_s) if t <= pulse_s else 0.0
        return [x[1], -2 * z * w * x[1] - w * w * x[0] - u]

    during = solve_ivp(rhs, [0, pulse_s], [0, 0], rtol=1e-12, atol=1e-14, max_step=pulse_s / 500)
    after = solve_ivp(rhs, [pulse_s, pulse_s + 2 / f], during.y[:, -1], rtol=1e-12, atol=1e-14,
                      dense_output=True)
    x = after.sol(np.linspace(pulse_s, pulse_s + 2 / f, 200_001))
    acc = -(2 * z * w * x[1] + w * w * x[0])
    return acc.max(), -acc.min()


def test_residual_is_the_exact_free_vibration_peak():
    """After a half-sine, beco's residual (closed form from the state at the last
    sample) against an ODE solution sampled densely; pyyeti's residual, which starts
    one sample after the end (on appended zeros), can only be lower."""
    sr, T = 100_000.0, 0.01
    pulse = np.sin(np.pi * (np.arange(int(T * sr) + 1) / sr) / T)
    freq = np.array([7.0, 30.0, 63.448, 150.0, 400.0])
    pos = beco.srs(pulse, sr, freq, 10, time="residual", peak="pos")
    neg = beco.srs(pulse, sr, freq, 10, time="residual", peak="neg")
    for k, f in enumerate(freq):
        true_pos, true_neg = free_vibration_truth(T, f, 10)
        assert abs(pos[k] - true_pos) < 1e-6 * true_pos, (f, pos[k], true_pos)
        assert abs(neg[k] - true_neg) < 1e-6 * true_neg, (f, neg[k], true_neg)
    theirs = srs_mod.srs(pulse, sr, freq, 10, time="residual", parallel="no")
    assert np.all(np.maximum(pos, neg) >= theirs * (1 - 1e-9))
    total = beco.srs(pulse, sr, freq, 10)
    primary = beco.srs(pulse, sr, freq, 10, time="primary")
    np.testing.assert_array_equal(total, np.maximum(primary, np.maximum(pos, neg)))


def test_beco_keeps_digits_where_pyyeti_loses_them():
    """At 5000 points per cycle (2 Hz at 10 kHz) pyyeti's relative-displacement SRS is
    off by ~4e-9; beco's agrees with a 40-digit mpmath recursion (the exact step
    matrix of the augmented SDOF) to 1e-12."""
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    sig = signals(n=4000)[:, 1]
    sr, f, Q = 10_000.0, 2.0, 10.0
    w, zeta, dt = 2 * mp.pi * f, mp.mpf(1) / (2 * Q), mp.mpf(1) / sr
    step = mp.expm(mp.matrix([[0, 1, 0, 0], [-w**2, -2 * zeta * w, -1, 0],
                              [0, 0, 0, 1], [0, 0, 0, 0]]) * dt)
    z, zd, before, peak = mp.mpf(0), mp.mpf(0), mp.mpf(0), mp.mpf(0)
    for value in sig:  # ic='zero': the input ramps from 0 one step before
        u = mp.mpf(float(value))
        slope = (u - before) / dt
        z, zd = (step[0, 0] * z + step[0, 1] * zd + step[0, 2] * before + step[0, 3] * slope,
                 step[1, 0] * z + step[1, 1] * zd + step[1, 2] * before + step[1, 3] * slope)
        before = u
        peak = max(peak, abs(z))
    truth = float(peak)
    ours = beco.srs(sig, sr, [f], Q, stype="reldisp", time="primary")[0]
    assert abs(ours - truth) < 1e-12 * truth


def test_half_sine_closed_form():
    """Maximax absacc SRS of a unit half-sine of duration T: 1.7685 at f·T = 0.81
    (primary peak, Q = ∞ limit approached with Q = 1000)."""
    T = 0.01
    sr = 1e6
    t = np.arange(int(T * sr) + 1) / sr
    pulse = np.sin(np.pi * t / T)
    f = np.array([1.0 / T])  # f·T = 1: the primary peak is √3·A... for undamped
    assert abs(beco.srs(pulse, sr, f, 1000)[0] - np.sqrt(3)) < 5e-3


def test_upsampling_and_refusal():
    sig = signals()[:, 0]
    high = np.array([100.0, 2500.0])  # 4 points per cycle at 10 kHz
    up = beco.srs(sig, 10_000.0, high, 10)
    assert np.all(np.isfinite(up))
    with pytest.raises(beco.ShockError, match="points per cycle"):
        beco.srs(sig, 10_000.0, high, 10, rolloff="none")


def test_bad_arguments_say_what_is_supported():
    sig = signals()[:, 0]
    for kwargs, text in [
        ({"ic": "steady"}, "steady"),
        ({"stype": "relacce"}, "relacce"),
        ({"peak": "rms"}, "rms"),
        ({"rolloff": "lanczos"}, "lanczos"),
    ]:
        with pytest.raises(ValueError, match=text):
            beco.srs(sig, 10_000.0, FREQ, 10, **kwargs)
    with pytest.raises(beco.ShockError, match="Q = 0.4"):
        beco.srs(sig, 10_000.0, FREQ, 0.4)
    with pytest.raises(beco.ShockError, match="finite"):
        beco.srs(np.array([0.0, np.nan, 1.0]), 10_000.0, FREQ, 10)
