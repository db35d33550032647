//! Shared helpers of the integration tests and benches: spec files, the shared folder,
//! random models.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Path of a shipped spec.
pub fn spec_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("specs")
        .join(name)
}

/// The shared folder (memorandum, MCAP fixtures): `$BECO_SHARED_DIR` or `../shared`.
pub fn shared_dir() -> PathBuf {
    std::env::var_os("BECO_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"))
}

/// A file or folder under the shared folder, or `None` when it is absent on a
/// developer's machine, with a message the test harness does not capture (so a skip is
/// never a silent "ok"). With `CI` or `BECO_SHARED_DIR` set the shared files are
/// required: a missing one fails the test.
pub fn shared_file(relative: &str) -> Option<PathBuf> {
    let path = shared_dir().join(relative);
    if path.exists() {
        return Some(path);
    }
    let required =
        std::env::var_os("CI").is_some() || std::env::var_os("BECO_SHARED_DIR").is_some();
    assert!(
        !required,
        "{} is missing; with CI or BECO_SHARED_DIR set the shared files are required",
        path.display()
    );
    use std::io::Write as _;
    let test = std::thread::current().name().unwrap_or("?").to_owned();
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: no {} (set BECO_SHARED_DIR to the shared folder)",
        path.display()
    );
    None
}

/// TOML text of a random tree of `n` joints (seeded): each joint `i > 1` hangs on a
/// random earlier joint. Inertias are log-uniform in [1e4, 1e7] lb·in², stiffnesses in
/// [1e8, 1e10] in·lb/rad; a fraction `massless` of the joints get zero inertia.
pub fn random_tree_spec(n: usize, seed: u64, massless: f64) -> String {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut text = format!("name = \"random tree n={n} seed={seed}\"\n\n");
    for id in 1..=n {
        let inertia = if id > 1 && rng.random::<f64>() < massless {
            0.0
        } else {
            10f64.powf(rng.random_range(4.0..7.0))
        };
        let station = id as f64 * 10.0;
        let _ = writeln!(
            text,
            "[[joints]]\nid = {id}\nstation = {station}\ninertia = {inertia:e}\n"
        );
    }
    for id in 2..=n {
        let parent = rng.random_range(1..id);
        let k = 10f64.powf(rng.random_range(8.0..10.0));
        let _ = writeln!(text, "[[springs]]\nbetween = [{parent}, {id}]\nk = {k:e}\n");
    }
    text
}

/// The "true" vehicle of the no-inverse-crime tests (issue #12): the Ranger final spec
/// with the payload spring 44–45 15 % softer, the adapter spring 43–44 8 % stiffer, the
/// engine branch 41–46 10 % softer and 2 % damping instead of 1 %.
pub fn perturbed_ranger_text() -> String {
    let nominal = std::fs::read_to_string(spec_path("ranger_final.toml")).expect("shipped spec");
    let replace = |text: String, from: &str, to: &str| {
        assert!(text.contains(from), "the shipped spec has no `{from}`");
        text.replacen(from, to, 1)
    };
    let text = replace(
        nominal,
        "{ between = [44, 45], k = 0.9520e8 }",
        "{ between = [44, 45], k = 0.8092e8 }",
    );
    let text = replace(
        text,
        "{ between = [43, 44], k = 0.1970e9 }",
        "{ between = [43, 44], k = 0.21276e9 }",
    );
    let text = replace(
        text,
        "{ between = [41, 46], k = 0.5980e8 }",
        "{ between = [41, 46], k = 0.5382e8 }",
    );
    replace(text, "default_zeta = 0.01", "default_zeta = 0.02")
}

/// The shipped nominal Ranger spec, `specs/ranger_final.toml`.
pub fn nominal_ranger() -> beco::model::Model {
    beco::model::Model::load(spec_path("ranger_final.toml"), Default::default()).unwrap()
}

/// The "true" vehicle of [`perturbed_ranger_text`].
pub fn perturbed_ranger() -> beco::model::Model {
    beco::model::Model::from_spec_str(&perturbed_ranger_text(), "true.toml", Default::default())
        .unwrap()
}

/// A scratch folder of one test (`group`, e.g. the test file, and `name`), of this
/// process, empty when first asked for.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-{group}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A path `name` in the scratch folder that the tests of `group` share (not emptied:
/// each test names its own files).
pub fn scratch_file(group: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("beco-{group}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs the `beco` binary with `args` in the package's root, as the README's examples do.
pub fn beco(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_beco"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("beco runs")
}

/// A synthetic flight written and read back, with its truth.
pub struct SyntheticFlight {
    pub path: PathBuf,
    pub record: beco::flight::FlightRecord,
    /// The true torque at the gimbal block, in·lb.
    pub truth_torque: Vec<f64>,
    /// The true torque's step without its pulsation ([`beco::response::BecoTorque::ramp`]),
    /// sampled as the truth is: what the dynamic part of the torque is taken from.
    pub truth_ramp: Vec<f64>,
}

/// A synthetic MCAP flight of `model` (`beco synth`'s defaults but the seed and SNR),
/// written into `dir` and read back, with its true torque.
pub fn synthetic_flight(
    model: &beco::model::Model,
    dir: &std::path::Path,
    seed: u64,
    snr_db: f64,
) -> SyntheticFlight {
    let options = beco::synth::SynthOptions {
        flight: format!("flight {seed}"),
        seed,
        snr_db,
        ..beco::synth::SynthOptions::default()
    };
    let synthetic = beco::synth::synthesize(model, &options).unwrap();
    let path = dir.join(format!("flight_{seed}.mcap"));
    let flight = beco::synth::metadata(&options, &synthetic, "test");
    beco::synth::write_mcap(&path, model, &synthetic, &flight, true).unwrap();
    let record = beco::flight::read_record(&path, &Default::default()).unwrap();
    let ramp = synthetic.torque.ramp();
    let truth_ramp = (0..synthetic.truth_torque.len())
        .map(|n| ramp.sample(n as f64 * synthetic.dt_s))
        .collect();
    SyntheticFlight {
        path,
        record,
        truth_torque: synthetic.truth_torque,
        truth_ramp,
    }
}
