//! Shared helpers of the integration tests and benches: spec files and random models.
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
