"""beco.Model against independent references: scipy's eigh on K and M assembled here
from the spec file, the modal FRF written out from those modes, and pyyeti's SolveUnc
integrating the modal equations of those modes."""

import numpy as np
import pytest
from scipy.linalg import eigh

import beco
from conftest import ROOT, assemble

SPECS = ["ranger_final", "surveyor_final"]


def reference_modes(name):
    ids, K, M = assemble(ROOT / "specs" / f"{name}.toml")
    w2, phi = eigh(K, np.diag(M))
    w2[0] = 0.0  # the one rigid-body mode of a connected free-free model
    return ids, K, M, w2, phi


@pytest.mark.parametrize("name", SPECS)
def test_modes_equal_eigh_of_the_assembled_matrices(name):
    ids, K, M, w2, phi = reference_modes(name)
    model = beco.Model.from_toml(ROOT / "specs" / f"{name}.toml")
    modes = model.modes()
    np.testing.assert_array_equal(modes.joint_ids, ids)
    assert modes.rigid_count == 1 and modes.frequency_hz[0] == 0.0
    np.testing.assert_allclose(modes.frequency_hz[1:], np.sqrt(w2[1:]) / (2 * np.pi), rtol=1e-9)
    np.testing.assert_allclose(modes.generalized_mass, 1.0, rtol=1e-10)
    np.testing.assert_allclose(model.mass_inertia, M, rtol=1e-15)
    # Shapes: equal up to sign where the mode is well separated from its neighbours.
    f = modes.frequency_hz
    for r in range(1, 20):
        gap = min(abs(f[r] - f[r - 1]), abs(f[r + 1] - f[r])) / f[r]
        if gap < 0.05:
            continue
        ours, theirs = modes.shapes[:, r], phi[:, r]
        sign = np.sign(ours @ (M * theirs))
        assert np.max(np.abs(ours - sign * theirs)) < 1e-7 * np.max(np.abs(theirs)), (name, r)
    # The largest component of each mode is positive (beco's sign rule).
    big = np.argmax(np.abs(modes.shapes), axis=0)
    assert np.all(modes.shapes[big, np.arange(len(f))] > 0)
    assert model.modes(count=5).shapes.shape == (len(ids), 5)


def test_frf_is_the_modal_sum_of_the_eigh_modes():
    ids, K, M, w2, phi = reference_modes("ranger_final")
    model = beco.Model.from_toml(ROOT / "specs" / "ranger_final.toml")
    i, o = list(ids).index(41), list(ids).index(43)
    freq = np.linspace(0.5, 150, 300)
    w = 2 * np.pi * freq
    zeta = 0.02
    angle = sum(
        phi[i, r] * phi[o, r] / (w2[r] - w**2 + 2j * zeta * np.sqrt(w2[r]) * w)
        for r in range(len(w2))
    )
    ours = model.frf("gimbal_block", 43, freq, quantity="angle", zeta=zeta)
    np.testing.assert_allclose(ours, angle, rtol=1e-7)
    acc = model.frf(41, "adapter_accelerometers", freq, zeta=zeta)
    np.testing.assert_allclose(acc, -(w**2) * angle, rtol=1e-7)


def test_transient_equals_pyyeti_solveunc():
    """A torque step plus a decaying sine at joint 41; θ̈ at 43 and the angle at 5,
    against SolveUnc on the eigh modes (exact for forces linear between samples)."""
    SolveUnc = pytest.importorskip("pyyeti.ode").SolveUnc
    ids, K, M, w2, phi = reference_modes("ranger_final")
    model = beco.Model.from_toml(ROOT / "specs" / "ranger_final.toml")
    dt, n, zeta = 1e-4, 4000, 0.01
    t = np.arange(n) * dt
    torque = 1000.0 * (t > 0.01) + 300.0 * np.exp(-20 * t) * np.sin(2 * np.pi * 35 * t)
    ours = model.simulate(torque, dt, "gimbal_block", [43, 5], quantity=["acceleration", "angle"],
                          zeta=zeta)
    i = list(ids).index(41)
    modal_force = np.outer(phi[i, :], torque)
    b = 2 * zeta * np.sqrt(w2)
    sol = SolveUnc(np.ones(len(w2)), b, w2, dt).tsolve(modal_force)
    acc43 = phi[list(ids).index(43), :] @ sol.a
    angle5 = phi[list(ids).index(5), :] @ sol.d
    assert ours.shape == (n, 2)
    assert np.max(np.abs(ours[:, 0] - acc43)) < 1e-8 * np.max(np.abs(acc43))
    assert np.max(np.abs(ours[:, 1] - angle5)) < 1e-8 * np.max(np.abs(angle5))


def test_from_matrices_is_the_spec_it_writes():
    ids, K, M, w2, phi = reference_modes("ranger_final")
    model = beco.Model.from_matrices(K, M, ids=ids, zeta=0.02, points={"gimbal_block": 41})
    np.testing.assert_allclose(model.modes().frequency_hz[1:], np.sqrt(w2[1:]) / (2 * np.pi),
                               rtol=1e-9)
    assert model.points == {"gimbal_block": 41}
    with pytest.raises(ValueError, match="free-free"):
        grounded = K.copy()
        grounded[0, 0] += 1.0e6
        beco.Model.from_matrices(grounded, M)
    with pytest.raises(ValueError, match="diagonal"):
        beco.Model.from_matrices(K, np.diag(M) + 1e-3)
    split = K.copy()  # cut the spring between the first two joints
    k01 = -split[0, 1]
    split[0, 1] = split[1, 0] = 0.0
    split[0, 0] -= k01
    split[1, 1] -= k01
    with pytest.raises(beco.ModelError, match="<from_matrices") as caught:
        beco.Model.from_matrices(split, M)
    print(caught.value)


def test_errors_carry_the_library_messages(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\njoints = [{ id = 1, station = 0, inertia = 1 }, '
                   '{ id = 2, station = 1, inertia = -5 }]\nsprings = [{ between = [1, 2], k = 1 }]\n')
    with pytest.raises(beco.ModelError) as caught:
        beco.Model.from_toml(bad)
    assert str(caught.value).startswith(f"{bad}:2:")
    assert "inertia" in str(caught.value)
    assert isinstance(caught.value, beco.BecoError)
    with pytest.raises(beco.ModelError, match="cannot read the spec"):
        beco.Model.from_toml(tmp_path / "missing.toml")
    model = beco.Model.from_toml(ROOT / "specs" / "ranger_final.toml")
    with pytest.raises(beco.ModelError, match="no point or joint named `nowhere`"):
        model.frf("nowhere", 43, [1.0])
    with pytest.raises(beco.ResponseError):
        model.simulate(np.ones(10), -1.0, 41, 43)
