"""beco.identify, beco.identify_free_decay and beco.update against independent
references: free decays written in closed form here (known frequencies, damping ratios,
amplitudes and phases), records of another vehicle (`beco synth` of
specs/test_vehicles/ranger_perturbed.toml) read with the nominal spec (no inverse
crime) against the perturbed vehicle's modes from scipy's eigh of its matrices
assembled here, and the command line's JSON for the same inputs."""

import hashlib
import json
import math
import pathlib
import threading
import time
import tomllib

import numpy as np
import pytest
from scipy.linalg import eigh

import beco
from conftest import ROOT, assemble, cli

NOMINAL = ROOT / "specs" / "ranger_final.toml"
PERTURBED = ROOT / "specs" / "test_vehicles" / "ranger_perturbed.toml"
SURVEY = ROOT / "docs" / "examples" / "perturbed_modes.csv"

# ln(true/nominal) of the parameters the perturbed vehicle changes (its header says).
TRUE_THETA = {
    "k 44-45": math.log(0.85),
    "k 43-44": math.log(1.08),
    "k 41-46": math.log(0.90),
    "zeta (all modes)": math.log(2.0),
}


def elastic_hz(spec):
    """Elastic natural frequencies of a spec, from scipy's eigh of K and M."""
    _, K, M = assemble(spec)
    w2 = eigh(K, np.diag(M), eigvals_only=True)
    return np.sqrt(np.clip(w2[1:], 0, None)) / (2 * np.pi)


def assert_same_json(got, expected, rtol=1e-9, where="$"):
    """The same structure, strings, integers and flags; floats to ``rtol`` (the
    extension and the command line are separate builds of the library, whose last bits
    can differ)."""
    if isinstance(expected, float) or isinstance(got, float):
        assert isinstance(got, (int, float)) and isinstance(expected, (int, float)), where
        assert got == pytest.approx(expected, rel=rtol, abs=1e-300), where
    elif isinstance(expected, dict):
        assert isinstance(got, dict) and got.keys() == expected.keys(), where
        for k in expected:
            assert_same_json(got[k], expected[k], rtol, f"{where}.{k}")
    elif isinstance(expected, list):
        assert isinstance(got, list) and len(got) == len(expected), where
        for i, (g, e) in enumerate(zip(got, expected)):
            assert_same_json(g, e, rtol, f"{where}[{i}]")
    else:
        assert got == expected, where


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """Four 30 dB flights of the perturbed vehicle, as `beco synth` writes them."""
    folder = tmp_path_factory.mktemp("perturbed")
    paths = []
    for seed in range(1, 5):
        path = folder / f"flight_{seed}.mcap"
        cli("synth", PERTURBED, "--out", path, "--seed", seed, "--flight", f"flight {seed}")
        paths.append(str(path))
    return paths


def decay(t, f_hz, zeta, amplitude, phase):
    w = 2 * np.pi * f_hz
    return amplitude * np.exp(-zeta * w * t) * np.cos(w * math.sqrt(1 - zeta**2) * t + phase)


MODES = [(12.3, 0.015, 1.0, 0.4), (37.7, 0.02, 0.6, -1.1), (81.2, 0.01, 0.3, 2.0)]


def closed_form(sr=1000.0, seconds=2.0):
    t = np.arange(int(sr * seconds)) / sr
    return sum(decay(t, *m) for m in MODES), t


def test_free_decay_noise_free_is_the_closed_form():
    signal, _ = closed_form()
    found = beco.identify_free_decay(signal, 1000.0, band=(0, 150))
    m = found.modes
    assert len(m.frequency_hz) == 3, found.rejected
    truth = np.array(MODES)
    np.testing.assert_allclose(m.frequency_hz, truth[:, 0], rtol=1e-6)
    np.testing.assert_allclose(m.damping_ratio, truth[:, 1], rtol=1e-5)
    np.testing.assert_allclose(m.amplitude[:, 0], truth[:, 2], rtol=1e-5)
    np.testing.assert_allclose(m.phase_rad[:, 0], truth[:, 3], atol=1e-5)
    assert found.band_hz == (0.0, 150.0) and found.decimation >= 1


def test_free_decay_with_noise_within_its_sigma():
    """Over seeded noise, each estimate's error against the closed form, in its own σ,
    has an RMS near 1 (the σ are neither optimistic nor pessimistic)."""
    clean, _ = closed_form()
    rng = np.random.default_rng(18)
    z = []
    for _ in range(12):
        found = beco.identify_free_decay(clean + 0.02 * rng.standard_normal(clean.size), 1000.0,
                                         band=(0, 150))
        m = found.modes
        assert len(m.frequency_hz) == 3
        truth = np.array(MODES)
        z.append((m.frequency_hz - truth[:, 0]) / m.frequency_std_hz)
        z.append((m.damping_ratio - truth[:, 1]) / m.damping_ratio_std)
    z = np.concatenate(z)
    assert np.all(np.abs(z) < 4.5), z
    rms = math.sqrt(np.mean(z**2))
    assert 0.6 < rms < 1.6, rms


def test_an_array_record_through_the_model(tmp_path):
    """Accelerometer channels (g) whose joint acceleration is a closed-form decay at
    2 % above the model's first elastic mode: identified at the decay's frequency and
    paired with mode 1, Δf % as the two frequencies give it."""
    model = beco.Model.from_toml(NOMINAL)
    f_model = elastic_hz(NOMINAL)[0]
    f_true, zeta = 1.02 * f_model, 0.012
    sr = 2000.0
    t = np.arange(3000) / sr
    theta = decay(t, f_true, zeta, 0.05, 0.3)  # rad/s² at joint 43
    g = 386.0
    sensors = model.sensors
    samples = np.column_stack(
        [theta * s["radius"] / (s["polarity"] * s["ratio"] * g) for s in sensors])
    found = beco.identify(samples, model, sr=sr, window=(0.0, 1.5))
    (rec,) = found.records
    _, converted = model.joint_acceleration(beco.Record.from_arrays(
        samples, 1 / sr, [s["name"] for s in sensors]))
    np.testing.assert_allclose(converted, theta, rtol=1e-6, atol=1e-12)
    assert rec.outputs == ["theta43_ddot"] and rec.window == {"source": "given"}
    i = int(np.argmax(rec.modes.amplitude[:, 0]))
    assert abs(rec.modes.frequency_hz[i] / f_true - 1) < 1e-6
    assert abs(rec.modes.damping_ratio[i] - zeta) < 1e-5
    assert abs(rec.modes.amplitude[i, 0] / 0.05 - 1) < 1e-5
    assert rec.pairing.elastic_index[i] == 1
    assert abs(rec.pairing.model_frequency_hz[i] / f_model - 1) < 1e-9
    assert abs(rec.pairing.delta_frequency_pct[i] - 2.0) < 1e-4
    assert abs(rec.pairing.delta_damping[i] - (zeta - 0.01)) < 1e-5


def test_perturbed_flights_show_the_perturbed_modes(flights):
    found = beco.identify(flights, spec=NOMINAL)
    assert [r.record for r in found.records] == [f"flight {s}" for s in range(1, 5)]
    true_hz = elastic_hz(PERTURBED)
    nominal_hz = elastic_hz(NOMINAL)
    for rec in found.records:
        paired = rec.pairing.elastic_index >= 0
        assert paired.sum() >= 4, rec
        for i in np.flatnonzero(paired):
            f, s = rec.modes.frequency_hz[i], rec.modes.frequency_std_hz[i]
            e = rec.pairing.elastic_index[i]
            assert rec.pairing.model_frequency_hz[i] == pytest.approx(nominal_hz[e - 1], rel=1e-9)
            assert rec.pairing.delta_frequency_pct[i] == pytest.approx(
                100 * (f / nominal_hz[e - 1] - 1), abs=1e-6)
            nearest = true_hz[np.argmin(np.abs(true_hz - f))]
            assert abs(f - nearest) < max(5 * s, 0.01 * nearest), (e, f, s, nearest)
        # The first mode (payload spring 15 % softer) moves about −5 % from the model.
        first = np.flatnonzero(rec.pairing.elastic_index == 1)[0]
        assert rec.pairing.delta_frequency_pct[first] == pytest.approx(
            100 * (true_hz[0] / nominal_hz[0] - 1), abs=0.6)
        assert "missing" in rec.not_shown.reason or "unresolved" in rec.not_shown.reason
    # Pooled over the four flights: mode 1 within its σ of the truth, 4 records.
    p = found.pooled
    k = int(np.flatnonzero(p.elastic_index == 1)[0])
    assert len(p.records[k]) == 4
    assert abs(p.frequency_hz[k] - true_hz[0]) < 4 * max(p.frequency_std_hz[k], 1e-3)
    assert abs(p.damping_ratio[k] - 0.02) < 0.006


def test_identify_equals_the_command_line(flights):
    expected = json.loads(cli("identify", *flights[:2], "--spec", NOMINAL, "--format", "json",
                              "--band", "5:150", "--max-order", "60"))
    found = beco.identify(flights[:2], spec=NOMINAL, band=(5, 150), max_order=60)
    assert_same_json(found.to_json(), expected)
    # A Record read from the file is the same record.
    again = beco.identify(beco.read_record(flights[0]), beco.Model.from_toml(NOMINAL),
                          band=(5, 150), max_order=60)
    assert again.records[0].to_json() == found.records[0].to_json()


def test_update_from_flights_moves_towards_the_perturbed_vehicle(flights, tmp_path):
    out = tmp_path / "updated.toml"
    args = ["update", NOMINAL, "--vary", "44-45,43-44,41-46", "--damping", "uniform",
            "--format", "json", "--out", out, "--records", *flights]
    expected = json.loads(cli(*args))
    u = beco.update(NOMINAL, records=flights, vary="44-45,43-44,41-46", damping="uniform")
    # The Levenberg–Marquardt iterations count steps along a flat valley (k 44-45 and
    # k 43-44 correlate at −0.99): the two builds' last bits make it 8 or 22 steps to the
    # same point (to 1e-11).
    # The merged 79–80 Hz pole's sensitivities are forward differences of an iterative
    # fit, which take the builds' last bits to 3e-7 of a near-zero correlation (7e-4) and
    # 3e-8 of a posterior σ.
    got, want = u.to_json(), dict(expected)
    assert got.pop("iterations") >= 1 and want.pop("iterations") >= 1
    assert_same_json(got, want, rtol=1e-6)
    # The same spec as `--out` wrote (same day, same inputs).
    assert_same_json(tomllib.loads(u.spec_text), tomllib.loads(out.read_text()), rtol=1e-6)
    assert u.converged
    assert u.parameters.name == list(TRUE_THETA)
    for name, theta, sigma_pct, seen in zip(u.parameters.name, u.parameters.theta,
                                            u.parameters.posterior_sigma_pct, u.parameters.seen):
        truth = TRUE_THETA[name]
        assert theta * truth > 0, (name, theta, truth)  # towards the perturbation
        if seen:
            assert abs(theta - truth) <= 2.5 * sigma_pct / 100, (name, theta, truth, sigma_pct)
    payload = u.parameters.name.index("k 44-45")
    assert u.parameters.change_pct[payload] < -5
    assert u.parameters.seen[payload]
    # The merged 79–80 Hz pair's one pole is not paired with either mode, and said so:
    # it is matched by the model's merged pole, one per flight.
    assert any("not separated" in w for w in u.left_out), u.left_out
    assert len(u.merged) == 4, u.merged
    assert [f.record for f in u.flights] == [f"flight {s}" for s in range(1, 5)]
    # Each record's SHA-256 is in the updated spec.
    for path in flights:
        assert hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest() in u.spec_text
    # The updated model's modes are nearer the perturbed vehicle's than the nominal ones.
    updated = u.model()
    true_hz = elastic_hz(PERTURBED)
    after = updated.modes().frequency_hz[1:]
    before = elastic_hz(NOMINAL)
    for t in u.targets:
        e = t["elastic_mode"] - 1
        assert abs(after[e] - true_hz[e]) < abs(before[e] - true_hz[e]), t
    np.testing.assert_allclose(u.matches.after_hz, after[u.matches.elastic_mode_after - 1],
                               rtol=1e-9)


def test_update_takes_what_identify_found_without_identifying_again(flights, tmp_path):
    """``beco.update(modes=beco.identify(...))``: an update made from the
    identifications alone (the records are gone when it runs), with the records' hashes
    in the updated spec; an identification made with another model is refused. It
    updates against the identifications as given (beco.identify's windows, those the
    nominal model's torque detects), where an update from the records identifies them
    again in the windows of its first pass's model and matches the pole of the 79–80 Hz
    pair by the model's merged pole (which needs the records' forcing): the two agree
    within the one pass's σ (the less informed of the two)."""
    vary = "44-45,43-44,41-46"
    copies = []
    for path in flights:
        copy = tmp_path / pathlib.Path(path).name
        copy.write_bytes(pathlib.Path(path).read_bytes())
        copies.append(str(copy))
    from_records = beco.update(NOMINAL, records=copies, vary=vary, damping="uniform")
    found = beco.identify(copies, spec=NOMINAL)
    for copy in copies:
        pathlib.Path(copy).unlink()
    u = beco.update(NOMINAL, modes=found, vary=vary, damping="uniform")
    assert [f.to_json() for f in u.flights] == [r.to_json() for r in found.records]
    assert u.records == from_records.records
    for name, theta, other, sigma_pct in zip(u.parameters.name, u.parameters.theta,
                                             from_records.parameters.theta,
                                             u.parameters.posterior_sigma_pct):
        assert abs(theta - other) <= 2 * sigma_pct / 100, (name, theta, other, sigma_pct)
    for path in flights:
        assert hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest() in u.spec_text
    with pytest.raises(beco.PipelineError, match="identified with another model"):
        beco.update(NOMINAL, modes=beco.identify(flights, spec=PERTURBED), vary=vary)


def test_update_from_a_table_equals_the_command_line():
    vary = ["44-45", "43-44", "41-46"]
    expected = json.loads(cli("update", NOMINAL, "--modes", SURVEY, "--vary", ",".join(vary),
                              "--format", "json"))
    u = beco.update(NOMINAL, modes=SURVEY, vary=vary)
    # The iteration count may differ between the two builds (see the flights' update).
    got, want = u.to_json(), dict(expected)
    assert got.pop("iterations") >= 1 and want.pop("iterations") >= 1
    assert_same_json(got, want, rtol=1e-8)
    # Rows of mappings are the same table.
    rows = [
        {"source": "survey", "frequency_hz": f, "frequency_std_hz": f / 1000,
         "damping_ratio": 0.02, "damping_std": 0.002}
        for f in (11.9322, 34.5487, 55.2579, 66.9463, 79.1037)
    ]
    from_rows = beco.update(beco.Model.from_toml(NOMINAL), modes=rows, vary=[(44, 45), (43, 44),
                                                                            (41, 46)])
    np.testing.assert_allclose(from_rows.parameters.after, u.parameters.after, rtol=1e-4)
    assert from_rows.records[0]["path"] == "<modes>"


def test_errors_carry_the_library_messages(tmp_path, flights):
    with pytest.raises(beco.FlightError, match="nope.mcap"):
        beco.identify(tmp_path / "nope.mcap", spec=NOMINAL)
    with pytest.raises(beco.PipelineError, match="not inside the record"):
        beco.identify(flights[0], spec=NOMINAL, window=(5.0, 9.0))
    with pytest.raises(ValueError, match="band"):
        beco.identify(flights[0], spec=NOMINAL, band=(50, 10))
    with pytest.raises(ValueError, match="max_order 1"):
        beco.identify(flights[0], spec=NOMINAL, max_order=1)
    with pytest.raises(beco.PipelineError, match="no spring between joints 1 and 45"):
        beco.update(NOMINAL, modes=SURVEY, vary="1-45")
    with pytest.raises(beco.ModelError, match="nowhere"):
        beco.update(NOMINAL, modes=SURVEY, vary_inertia="nowhere")
    with pytest.raises(ValueError, match="uniform, per-mode or none"):
        beco.update(NOMINAL, modes=SURVEY, damping="some")
    with pytest.raises(ValueError, match="one of records"):
        beco.update(NOMINAL, modes=SURVEY, records=flights)
    bad = tmp_path / "bad.csv"
    bad.write_text("source,frequency_hz\nx,abc\n")
    with pytest.raises(beco.PipelineError, match="bad.csv:2"):
        beco.update(NOMINAL, modes=bad, vary="44-45")
    # Of several records, one that fails is listed and warned of; the others stand.
    with pytest.warns(UserWarning, match="nope.mcap"):
        found = beco.identify([flights[0], tmp_path / "nope.mcap"], spec=NOMINAL)
    assert len(found.records) == 1 and isinstance(found.failed[0][1], beco.FlightError)


def test_identify_releases_the_gil(flights):
    done = threading.Event()
    ticks = 0

    def work():
        beco.identify(flights, spec=NOMINAL)
        done.set()

    worker = threading.Thread(target=work)
    worker.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.0005)
    worker.join()
    assert ticks >= 10, ticks
