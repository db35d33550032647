"""Records with strain-gauge channels from a generator that shares no code with beco.

The vehicle is the Ranger final spec's, assembled here from the TOML text
(`conftest.assemble`), with the adapter and spacecraft springs 2-3 % off and 25 % more
damping (records never come from the model that reads them). Its motion under a
closed-form cutoff torque at the gimbal block is integrated in physical coordinates by
Newmark's average-acceleration method (8 steps per sample, the torque linear between
samples), the damping matrix `M Φ diag(2ζω) Φᵀ M` from numpy's own eigen-solution. The
channels are the spec's adapter accelerometers (θ̈ × radius / (ratio × g)) and a gauge on
the Agena base spring (k·(θ4 − θ5)), each with Gaussian noise at 30 dB against its own
RMS, written as CSV files.

- beco's `deconvolve` recovers the torque from each kind alone and from both within the
  noise, the combination no worse than the better alone;
- `beco qualify` (a spec whose sensors include the gauge, `--output` the gauge alone or
  with the accelerometers) and `beco batch` on three such flights, from records that
  carry only the gauge and from records with the accelerometers too: the torque they
  recover is the generator's within the noise; qualify's run of the record's truth
  through the Surveyor target is the same Newmark integration of the Surveyor spec's
  matrices to 0.5 %; the maximax SRS of the target's response to the recovered torque
  is within 1 dB of that of its response to the true torque (band-limited), computed
  here by that integration and scipy's `lsim` of each single-degree-of-freedom system
  (beco's SRS is Smallwood's ramp-invariant filter); batch gives qualify's torque and
  spectra.
"""

import json

import numpy as np
import pytest
import tomllib

import beco
from conftest import ROOT, assemble, cli

SPEC = ROOT / "specs" / "ranger_final.toml"
TARGET = ROOT / "specs" / "surveyor_final.toml"
GAUGE = '[[sensors]]\nname = "sg_agena"\nkind = "strain"\nspring = [4, 5]\n'
RATE_HZ, DURATION_S, SUBSTEPS = 4000.0, 1.5, 8
BAND_HZ = (0.0, 200.0)
# The vehicle's springs against the spec's.
SCALE = {(44, 45): 0.97, (5, 43): 1.02}
# Three flights: (torque level in·lb, pulsation Hz, onset s, noise seed).
FLIGHTS = [(9000.0, 66.0, 0.4, 41), (8200.0, 58.0, 0.45, 42), (9800.0, 72.0, 0.5, 43)]
SRS_Q = 10.0


def spec_with_gauge(tmp_path):
    text = SPEC.read_text()
    at = text.index("# Table 4")
    path = tmp_path / "ranger_with_gauge.toml"
    path.write_text(text[:at] + GAUGE + "\n" + text[at:])
    return path


def structure(spec_path, zeta, stiffness_scale=None):
    """(index of each joint id, K, M, C) of a spec's vehicle with modal damping `zeta`."""
    ids, K, M = assemble(spec_path, stiffness_scale=stiffness_scale)
    # Mass-normalized modes of K φ = ω² M φ (Φᵀ M Φ = I) by numpy's symmetric solver.
    m_half = 1.0 / np.sqrt(M)
    omega2, psi = np.linalg.eigh(m_half[:, None] * K * m_half[None, :])
    phi = m_half[:, None] * psi
    elastic = omega2 > 1e-9 * omega2.max()
    m_phi = M[:, None] * phi[:, elastic]
    C = m_phi @ np.diag(2.0 * zeta * np.sqrt(omega2[elastic])) @ m_phi.T
    return {j: i for i, j in enumerate(ids)}, K, M, C


def vehicle(spec):
    """The perturbed flown vehicle."""
    return structure(SPEC, 1.25 * spec["damping"]["default_zeta"], SCALE)


def cutoff_torque(t, level, pulsation_hz, onset_s):
    """The thrust torque decaying with a damped pulsation on it, in·lb."""
    tau = np.maximum(t - onset_s, 0.0)
    pulsation = 0.3 * np.exp(-tau / 0.05) * np.sin(2 * np.pi * pulsation_hz * tau)
    torque = level * (1 - np.exp(-tau / 0.002)) * np.exp(-tau / 0.1) * (1 + pulsation)
    return np.where(t > onset_s, torque, 0.0)


def newmark(K, M, C, load, torque, h, substeps):
    """Average-acceleration Newmark (β = 1/4, γ = 1/2) of M θ̈ + C θ̇ + K θ = load·T(t)
    from rest, `substeps` steps of `h` per sample, T linear between samples: the angles
    and accelerations at the samples. One step is linear in the state (θ, θ̇, θ̈) and the
    new torque; the `substeps` steps of a sample are composed into one map."""
    n = len(M)
    Md = np.diag(M)
    solve = np.linalg.inv(K + (2.0 / h) * C + (4.0 / h**2) * Md)
    eye = np.eye(n)
    # θ' = S (f + Md (4/h² θ + 4/h v + a) + C (2/h θ + v)); v' = 2/h (θ' − θ) − v;
    # a' = 4/h² (θ' − θ) − 4/h v − a.
    theta_new = solve @ np.hstack([Md * 4.0 / h**2 + C * 2.0 / h, Md * 4.0 / h + C, Md])
    step = np.vstack(
        [
            theta_new,
            (2.0 / h) * (theta_new - np.hstack([eye, 0 * eye, 0 * eye])) - np.hstack([0 * eye, eye, 0 * eye]),
            (4.0 / h**2) * (theta_new - np.hstack([eye, 0 * eye, 0 * eye]))
            - np.hstack([0 * eye, (4.0 / h) * eye, eye]),
        ]
    )
    force = np.concatenate([solve @ load, (2.0 / h) * (solve @ load), (4.0 / h**2) * (solve @ load)])
    # Over one sample: x_{k+1} = A x_k + g0 T_k + g1 T_{k+1}.
    A, g0, g1 = np.eye(3 * n), np.zeros(3 * n), np.zeros(3 * n)
    for s in range(substeps):
        u = (s + 1) / substeps
        A, g0, g1 = step @ A, step @ g0 + (1 - u) * force, step @ g1 + u * force
    state = np.zeros(3 * n)  # at rest, T(0) = 0
    states = [state]
    for k in range(len(torque) - 1):
        state = A @ state + g0 * torque[k] + g1 * torque[k + 1]
        states.append(state)
    states = np.array(states)
    return states[:, :n], states[:, 2 * n :]


def band_limited(x, dt):
    spectrum = np.fft.rfft(x)
    f = np.fft.rfftfreq(len(x), dt)
    spectrum[(f < BAND_HZ[0]) | (f > BAND_HZ[1])] = 0.0
    return np.fft.irfft(spectrum, len(x))


def flight_record(spec, index, K, M, C, flight, path, channels=None, truth=False):
    """Integrates one flight, writes its noisy channels (`channels`: the names kept, all
    of the spec's sensors by default) as CSV at `path`, with the true torque as a column
    `truth_torque_in_lb` when `truth`; returns the true torque."""
    level, pulsation_hz, onset_s, seed = flight
    dt = 1.0 / RATE_HZ
    t = np.arange(int(DURATION_S * RATE_HZ)) * dt
    torque = cutoff_torque(t, level, pulsation_hz, onset_s)
    load = np.zeros(len(M))
    load[index[spec["points"]["gimbal_block"]]] = 1.0
    angles, accelerations = newmark(K, M, C, load, torque, dt / SUBSTEPS, SUBSTEPS)
    # The generator against a closed form: springs and damping pass torque on, so the
    # inertia torques sum to the applied torque at every sample.
    np.testing.assert_allclose(accelerations @ M, torque, rtol=0, atol=1e-6 * np.max(torque))

    g = spec.get("units", {}).get("g", 386.0)
    rng = np.random.default_rng(seed)
    columns = {}
    for sensor in spec["sensors"]:
        if sensor.get("kind", "accelerometer") == "strain":
            a, b = (index[j] for j in sensor["spring"])
            k = -K[a, b]  # the one spring between a and b
            clean = k * (angles[:, a] - angles[:, b]) / sensor.get("polarity", 1.0)
        else:
            gain = sensor.get("polarity", 1.0) * sensor.get("ratio", 1.0) * g / sensor["radius"]
            clean = accelerations[:, index[sensor["joint"]]] / gain
        sigma = np.sqrt(np.mean(clean**2)) / 10 ** (30.0 / 20.0)
        noisy = clean + sigma * rng.standard_normal(len(clean))
        if channels is None or sensor["name"] in channels:
            columns[sensor["name"]] = noisy
    if truth:
        columns["truth_torque_in_lb"] = torque
    header = "time_s," + ",".join(columns)
    np.savetxt(path, np.column_stack([t, *columns.values()]), delimiter=",", header=header, comments="", fmt="%.12e")
    return torque


def test_records_of_a_numpy_newmark_generator_are_recovered_within_the_noise(tmp_path):
    spec_path = spec_with_gauge(tmp_path)
    spec = tomllib.loads(spec_path.read_text())
    index, K, M, C = vehicle(spec)
    record = tmp_path / "independent.csv"
    torque = flight_record(spec, index, K, M, C, FLIGHTS[0], record)
    dt = 1.0 / RATE_HZ

    model = beco.Model.from_toml(spec_path)
    reference = band_limited(torque, dt)
    rms = np.sqrt(np.mean(reference**2))

    def recovered(output):
        rec = beco.deconvolve(str(record), model, output=output)
        assert rec.band_hz == BAND_HZ
        error = np.linalg.norm(band_limited(rec.torque - torque, dt)) / np.linalg.norm(reference)
        return error, float(np.max(rec.torque_std)) / rms

    results = {name: recovered(output) for name, output in [("accelerometers", "43"), ("strain", "sg_agena"), ("both", "43,sg_agena")]}
    print(results)
    for name, (error, noise) in results.items():
        # Within the noise: of the order of its 1σ (a model 2-3 % off adds its share).
        assert error < 2.5 * noise + 0.005, (name, error, noise)
    both = results["both"][0]
    assert both <= 1.05 * min(results["accelerometers"][0], results["strain"][0]), results


def read_csv(path):
    """{column: values} of a CSV file with a header line."""
    with open(path) as f:
        names = f.readline().strip().split(",")
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: values[:, i] for i, name in enumerate(names)}


def field_joint_acceleration(torque):
    """The Surveyor target's field-joint angular acceleration under `torque` at its
    gimbal block (rad/s², the torque in in·lb), by the same Newmark integration of the
    target spec's own matrices."""
    target = tomllib.loads(TARGET.read_text())
    index, K, M, C = structure(TARGET, target["damping"]["default_zeta"])
    load = np.zeros(len(M))
    load[index[target["points"]["gimbal_block"]]] = 1.0
    dt = 1.0 / RATE_HZ
    _, accelerations = newmark(K, M, C, load, torque, dt / SUBSTEPS, SUBSTEPS)
    return accelerations[:, index[target["points"]["field_joint"]]]


def maximax_srs(acceleration, frequency_hz, dt):
    """Maximax absolute-acceleration SRS (Q = 10) by scipy's `lsim` of each base-driven
    single-degree-of-freedom system over the samples (input linear between them), and
    its free vibration after the last one (input zero), sampled 256 times per cycle."""
    from scipy.signal import lsim

    zeta = 1.0 / (2.0 * SRS_Q)
    t = np.arange(len(acceleration)) * dt
    peaks = []
    for f in frequency_hz:
        w = 2 * np.pi * f
        # z = x − y: z̈ + 2ζω ż + ω² z = −ÿ; absolute acceleration −(2ζω ż + ω² z).
        A = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
        B = np.array([[0.0], [-1.0]])
        Cout = np.array([[-w * w, -2 * zeta * w]])
        _, y, x = lsim((A, B, Cout, np.zeros((1, 1))), acceleration, t, interp=True)
        tail = np.linspace(0.0, 2.0 / f, 513)
        _, y_free, _ = lsim((A, B, Cout, np.zeros((1, 1))), np.zeros_like(tail), tail, X0=x[-1])
        peaks.append(max(np.max(np.abs(y)), np.max(np.abs(y_free))))
    return np.array(peaks)


@pytest.mark.parametrize("kind", ["strain", "strain_and_accelerometers"])
def test_qualify_and_batch_on_records_of_the_numpy_generator(tmp_path, kind):
    spec_path = spec_with_gauge(tmp_path)
    spec = tomllib.loads(spec_path.read_text())
    index, K, M, C = vehicle(spec)
    channels, output = {
        "strain": (["sg_agena"], "sg_agena"),
        "strain_and_accelerometers": (None, "43,sg_agena"),
    }[kind]
    records = tmp_path / "records"
    records.mkdir()
    truths = {}
    for number, flight in enumerate(FLIGHTS):
        path = records / f"flight_{number}.csv"
        truths[path.stem] = flight_record(spec, index, K, M, C, flight, path, channels, truth=True)

    out = tmp_path / "qualify"
    common = ["--spec", spec_path, "--output", output]
    cli("qualify", records, *common, "--target", TARGET, "--out", out, "--plots", "none", "--allow-exceed")
    batch = tmp_path / "batch"
    cli("batch", records, *common, "--target", TARGET, "--out", batch)
    summary = json.loads((out / "summary.json").read_text())
    frequency_hz = np.array(summary["frequency_hz"])
    srs_qualify = read_csv(out / "srs.csv")
    batch_summary = json.loads((batch / "summary.json").read_text())
    assert [r["status"] for r in batch_summary["records"]] == ["ok"] * len(FLIGHTS), batch_summary

    dt = 1.0 / RATE_HZ
    for stem, torque in truths.items():
        reference = band_limited(torque, dt)
        rms = np.sqrt(np.mean(reference**2))
        flight = read_csv(out / "flights" / f"{stem}.csv")
        recovered = flight["torque_41_in_lb"]
        noise = float(np.max(flight["torque_41_std_in_lb"])) / rms
        error = np.linalg.norm(band_limited(recovered - torque, dt)) / np.linalg.norm(reference)
        # Within the noise, as deconvolve's (a model 2-3 % off adds its share).
        assert error < 2.5 * noise + 0.005, (kind, stem, error, noise)

        # The record's truth carried to the target by qualify against the same torque
        # through the numpy integration of the target's matrices.
        truth_response = field_joint_acceleration(torque)
        carried_truth = flight["truth_target_theta16_ddot_rad_s2"]
        carrier_error = np.linalg.norm(carried_truth - truth_response) / np.linalg.norm(truth_response)
        assert carrier_error < 0.005, (kind, stem, carrier_error)
        # The spectrum of the target's response to the recovered torque against that of
        # its response to the true torque in the recovered torque's band.
        truth_srs = maximax_srs(field_joint_acceleration(reference), frequency_hz, dt)
        srs = srs_qualify[f"srs_{stem}_rad_s2"]
        np.testing.assert_array_equal(srs_qualify["frequency_hz"], frequency_hz)
        db = 20 * np.log10(srs / truth_srs)
        print(
            f"{kind} {stem}: torque {error:.4f} (noise {noise:.4f}), carrier {carrier_error:.5f}, "
            f"SRS {db.min():+.2f}..{db.max():+.2f} dB, median |dB| {np.median(np.abs(db)):.3f}"
        )
        # The torque's error, noise and the model's share (larger near a mode, where the
        # vehicle is 2-3 % off), is local in frequency, as the SRS is: within 1 dB at
        # every frequency (the test specification's tolerance is -1.5 dB).
        assert np.max(np.abs(db)) < 1.0, (kind, stem, db)

        # batch runs the same chain on the same record: the same torque and spectra.
        folder = batch / "records" / f"{stem}.csv"
        batch_torque = read_csv(folder / "torque.csv")["torque_41_in_lb"]
        np.testing.assert_allclose(batch_torque, recovered, rtol=0, atol=1e-9 * np.max(np.abs(recovered)))
        batch_srs = read_csv(folder / "srs.csv")
        np.testing.assert_allclose(batch_srs["frequency_hz"], frequency_hz)
        np.testing.assert_allclose(batch_srs["srs_target_theta16_maximax_rad_s2"], srs, rtol=1e-9)
