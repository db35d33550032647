"""Records with strain-gauge channels from a generator that shares no code with beco.

The vehicle is the Ranger final spec's, assembled here from the TOML text
(`conftest.assemble`), with the adapter and spacecraft springs 2-3 % off and 25 % more
damping (records never come from the model that reads them). Its motion under a
closed-form cutoff torque at the gimbal block is integrated in physical coordinates by
Newmark's average-acceleration method (8 steps per sample, the torque linear between
samples), the damping matrix `M Φ diag(2ζω) Φᵀ M` from numpy's own eigen-solution. The
channels are the spec's adapter accelerometers (θ̈ × radius / (ratio × g)) and a gauge on
the Agena base spring (k·(θ4 − θ5)), each with Gaussian noise at 30 dB against its own
RMS, written as a CSV file. beco's `deconvolve` recovers the torque from each kind alone
and from both within the noise, the combination no worse than the better alone.
"""

import numpy as np
import tomllib

import beco
from conftest import ROOT, assemble

SPEC = ROOT / "specs" / "ranger_final.toml"
GAUGE = '[[sensors]]\nname = "sg_agena"\nkind = "strain"\nspring = [4, 5]\n'
RATE_HZ, DURATION_S, ONSET_S, SUBSTEPS = 4000.0, 1.5, 0.4, 8
BAND_HZ = (0.0, 200.0)
# The vehicle's springs against the spec's.
SCALE = {(44, 45): 0.97, (5, 43): 1.02}


def spec_with_gauge(tmp_path):
    text = SPEC.read_text()
    at = text.index("# Table 4")
    path = tmp_path / "ranger_with_gauge.toml"
    path.write_text(text[:at] + GAUGE + "\n" + text[at:])
    return path


def vehicle(spec):
    """(index of each joint id, K, M, C) of the perturbed vehicle."""
    ids, K, M = assemble(SPEC, stiffness_scale=SCALE)
    zeta = 1.25 * spec["damping"]["default_zeta"]
    # Mass-normalized modes of K φ = ω² M φ (Φᵀ M Φ = I) by numpy's symmetric solver.
    m_half = 1.0 / np.sqrt(M)
    omega2, psi = np.linalg.eigh(m_half[:, None] * K * m_half[None, :])
    phi = m_half[:, None] * psi
    elastic = omega2 > 1e-9 * omega2.max()
    m_phi = M[:, None] * phi[:, elastic]
    C = m_phi @ np.diag(2.0 * zeta * np.sqrt(omega2[elastic])) @ m_phi.T
    return {j: i for i, j in enumerate(ids)}, K, M, C


def cutoff_torque(t):
    """The thrust torque decaying with a damped 66 Hz pulsation on it, in·lb."""
    tau = np.maximum(t - ONSET_S, 0.0)
    pulsation = 0.3 * np.exp(-tau / 0.05) * np.sin(2 * np.pi * 66.0 * tau)
    torque = 9000.0 * (1 - np.exp(-tau / 0.002)) * np.exp(-tau / 0.1) * (1 + pulsation)
    return np.where(t > ONSET_S, torque, 0.0)


def newmark(K, M, C, load, torque, h, substeps):
    """Average-acceleration Newmark (β = 1/4, γ = 1/2) of M θ̈ + C θ̇ + K θ = load·T(t)
    from rest, `substeps` steps of `h` per sample, T linear between samples: the angles
    and accelerations at the samples."""
    Md = np.diag(M)
    effective = K + (2.0 / h) * C + (4.0 / h**2) * Md
    solve = np.linalg.inv(effective)
    n = len(M)
    theta, velocity = np.zeros(n), np.zeros(n)
    acceleration = np.zeros(n)  # at rest, T(0) = 0
    angles, accelerations = [theta.copy()], [acceleration.copy()]
    for k in range(len(torque) - 1):
        for s in range(substeps):
            u = (s + 1) / substeps
            force = load * (torque[k] + u * (torque[k + 1] - torque[k]))
            rhs = force + Md @ ((4.0 / h**2) * theta + (4.0 / h) * velocity + acceleration) + C @ (
                (2.0 / h) * theta + velocity
            )
            new = solve @ rhs
            new_velocity = (2.0 / h) * (new - theta) - velocity
            acceleration = (4.0 / h**2) * (new - theta) - (4.0 / h) * velocity - acceleration
            theta, velocity = new, new_velocity
        angles.append(theta.copy())
        accelerations.append(acceleration.copy())
    return np.array(angles), np.array(accelerations)


def band_limited(x, dt):
    spectrum = np.fft.rfft(x)
    f = np.fft.rfftfreq(len(x), dt)
    spectrum[(f < BAND_HZ[0]) | (f > BAND_HZ[1])] = 0.0
    return np.fft.irfft(spectrum, len(x))


def test_records_of_a_numpy_newmark_generator_are_recovered_within_the_noise(tmp_path):
    spec_path = spec_with_gauge(tmp_path)
    spec = tomllib.loads(spec_path.read_text())
    index, K, M, C = vehicle(spec)
    dt = 1.0 / RATE_HZ
    t = np.arange(int(DURATION_S * RATE_HZ)) * dt
    torque = cutoff_torque(t)
    load = np.zeros(len(M))
    load[index[spec["points"]["gimbal_block"]]] = 1.0
    angles, accelerations = newmark(K, M, C, load, torque, dt / SUBSTEPS, SUBSTEPS)
    # The generator against a closed form: springs and damping pass torque on, so the
    # inertia torques sum to the applied torque at every sample.
    np.testing.assert_allclose(accelerations @ M, torque, rtol=0, atol=1e-6 * np.max(torque))

    g = spec.get("units", {}).get("g", 386.0)
    rng = np.random.default_rng(41)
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
        columns[sensor["name"]] = clean + sigma * rng.standard_normal(len(clean))
    record = tmp_path / "independent.csv"
    header = "time_s," + ",".join(columns)
    np.savetxt(record, np.column_stack([t, *columns.values()]), delimiter=",", header=header, comments="", fmt="%.12e")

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
