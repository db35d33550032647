"""Records and the recovery chain from Python: channels with their times against the
files' own contents, the torque recovered from the shipped records against the true
torque the synthetic records carry, arrays as records, errors naming file and place,
and the GIL released in long calls."""

import json
import threading
import time

import numpy as np
import pytest

import beco
from conftest import ROOT

RECORD = ROOT / "flight_data" / "ranger_vi.mcap"
UFF_FIXTURES = ROOT / "tests" / "fixtures" / "uff"
SPEC = ROOT / "specs" / "ranger_final.toml"


def test_csv_channels_are_the_file_columns(tmp_path):
    t = np.arange(500) / 2000.0
    a = np.sin(2 * np.pi * 30 * t) * 0.01
    b = np.cos(2 * np.pi * 12 * t) * 0.02
    path = tmp_path / "r.csv"
    np.savetxt(path, np.column_stack([t + 3.0, a, b]), delimiter=",",
               header="time_s,ch12,ch11", comments="", fmt="%.17g")
    record = beco.read_record(path)
    assert record.format == "csv" and record.channel_names == ["ch12", "ch11"]
    ch = record.channel("ch12")
    np.testing.assert_array_equal(ch["values"], a)
    np.testing.assert_allclose(ch["time_s"], t, atol=1e-9)
    assert ch["times_ns"][0] == 3_000_000_000
    assert abs(ch["sample_rate_hz"] - 2000.0) < 1e-6
    assert record.problems == []


@pytest.mark.parametrize("name", ["time_ascii.uff", "time_binary.uff", "time_ascii_single.uff"])
def test_universal_file_channels_are_what_pyuff_reads(name):
    # The fixtures were written by pyuff; pyuff_read.json holds what pyuff reads back.
    oracle = json.loads((UFF_FIXTURES / "pyuff_read.json").read_text())["files"][name]
    record = beco.read_record(UFF_FIXTURES / name)
    assert record.format == "uff"
    assert record.channel_names == [d["id1"] for d in oracle]
    rtol = 1e-7 if "single" in name else 1e-15
    for dataset in oracle:
        ch = record.channel(dataset["id1"])
        np.testing.assert_allclose(ch["values"], dataset["data"], rtol=rtol, atol=0)
        np.testing.assert_allclose(ch["time_s"], dataset["x"], rtol=0, atol=1e-9)


def test_universal_file_channels_renamed_in_file_order():
    record = beco.read_record(UFF_FIXTURES / "time_ascii.uff", channels=["a", "b"])
    assert record.channel_names == ["a", "b"]


def test_shipped_record_and_its_recovered_torque():
    record = beco.read_record(RECORD)
    assert record.format == "mcap" and not record.partial
    assert record.flight["flight"] == "Ranger VI"
    model = beco.Model.from_toml(SPEC)
    rec = beco.deconvolve(record, model)
    truth = record.channel("/truth/torque")
    assert len(truth["values"]) == len(rec.torque)
    # The record was synthesized with the spec model: the recovered torque within the
    # README's 0.7-0.9 % (here: 2 %) of the truth in L2 over the record.
    err = np.linalg.norm(rec.torque - truth["values"]) / np.linalg.norm(truth["values"])
    assert err < 0.02, err
    assert rec.band_hz == (0.0, 200.0) and rec.torque_std > 0
    np.testing.assert_allclose(rec.torque_hi - rec.torque_lo, 2 * rec.torque_std, rtol=1e-12)
    assert rec.diagnostics["criterion"] == "gcv"
    assert rec.diagnostics["onset_source"] == "metadata"
    assert rec.diagnostics["input_joint"] == 41 and rec.diagnostics["output_joint"] == 43
    # θ̈43 as the library converts it.
    t, theta = model.joint_acceleration(record)
    np.testing.assert_array_equal(theta, rec.measured)
    # The same through a path, and with options.
    again = beco.deconvolve(str(RECORD), model, lam="lcurve", band=(0, 150), end="level")
    assert again.diagnostics["criterion"] != "gcv" and again.band_hz == (0.0, 150.0)


def test_an_array_is_a_record():
    record = beco.read_record(RECORD)
    model = beco.Model.from_toml(SPEC)
    names = [s["name"] for s in model.sensors]
    topics = [s["topic"] for s in model.sensors]
    samples = np.column_stack([record.channel(t)["values"] for t in topics])
    dt = 1.0 / record.channel(topics[0])["sample_rate_hz"]
    event = (int(record.flight["event_time_ns"]) - record.start_ns) * 1e-9
    from_file = beco.deconvolve(record, model)
    from_array = beco.deconvolve(samples, model, dt=dt, channels=names, event_time=event)
    np.testing.assert_allclose(from_array.torque, from_file.torque, rtol=0, atol=1e-9 * np.max(np.abs(from_file.torque)))
    # Default channel names: the output joint's sensors in spec order.
    default = beco.deconvolve(samples, model, dt=dt, event_time=event)
    np.testing.assert_array_equal(default.torque, from_array.torque)
    with pytest.raises(ValueError, match="dt"):
        beco.deconvolve(samples, model)


def test_errors_name_the_file_and_the_place(tmp_path):
    with pytest.raises(beco.FlightError, match="unknown record format"):
        beco.read_record(tmp_path / "x.txt")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(RECORD.read_bytes()[:30])
    with pytest.raises(beco.FlightError) as caught:
        rec = beco.read_record(cut)
        beco.deconvolve(rec, beco.Model.from_toml(SPEC))
    assert str(cut) in str(caught.value)
    bad = tmp_path / "nan.csv"
    bad.write_text("time_s,ch12,ch11\n" + "".join(f"{i/1000},{'nan' if i == 40 else 0.0},0.0\n" for i in range(100)))
    record = beco.read_record(bad)
    assert any("ch12" in p for p in record.problems)
    with pytest.raises(beco.BecoError, match="ch12"):
        beco.deconvolve(record, beco.Model.from_toml(SPEC))
    with pytest.raises(beco.FlightError, match="no channel `nope`"):
        record.channel("nope")


def test_long_calls_release_the_gil():
    """While beco.srs runs in one thread, another keeps running Python."""
    sig = np.random.default_rng(1).standard_normal(1_000_000)
    freq = np.geomspace(1, 1000, 50)
    done = threading.Event()
    ticks = 0

    def work():
        beco.srs(sig, 10_000.0, freq, 10)
        done.set()

    worker = threading.Thread(target=work)
    start = time.perf_counter()
    worker.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.0005)
    worker.join()
    elapsed = time.perf_counter() - start
    # Holding the GIL for the call (≥ 0.1 s), the loop could not tick during it.
    assert ticks >= 10, (elapsed, ticks)
