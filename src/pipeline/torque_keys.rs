//! Torques in serialized records (JSON) under keys named by their unit system
//! ([`System::torque_name`]: `torque_peak_in_lb`, `torque_peak_n_m`), and read back
//! under either suffix: files written before the keys followed the spec's units said
//! `_in_lb` for every spec, with the values in the spec's torque unit.

use crate::units::System;
use serde::de::{Deserialize, Deserializer, IgnoredAny, MapAccess, Visitor};
use serde::ser::{Serialize, SerializeMap, Serializer};
use std::fmt;
use std::marker::PhantomData;

/// Writes `entries` (stem, value) as a map, each key `stem` with `units`' suffix.
pub(crate) fn serialize<S: Serializer, T: Serialize>(
    serializer: S,
    units: System,
    entries: &[(&str, &T)],
) -> Result<S::Ok, S::Error> {
    let mut map = serializer.serialize_map(Some(entries.len()))?;
    serialize_entries(&mut map, units, entries)?;
    map.end()
}

/// Writes `entries` (stem, value) into `map`, each key `stem` with `units`' suffix.
pub(crate) fn serialize_entries<M: SerializeMap, T: Serialize>(
    map: &mut M,
    units: System,
    entries: &[(&str, &T)],
) -> Result<(), M::Error> {
    for (stem, value) in entries {
        map.serialize_entry(&units.torque_name(stem), value)?;
    }
    Ok(())
}

/// Reads the values of `stems` from a map whose keys carry a torque suffix (other keys
/// are skipped): the system of the last key read (the inch-pound one when there is
/// none) and each stem's value, `None` where absent.
pub(crate) fn deserialize<'de, D: Deserializer<'de>, T: Deserialize<'de>, const N: usize>(
    deserializer: D,
    stems: [&'static str; N],
) -> Result<(System, [Option<T>; N]), D::Error> {
    struct Keys<T, const N: usize>([&'static str; N], PhantomData<T>);
    impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for Keys<T, N> {
        type Value = (System, [Option<T>; N]);
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "torques {:?} with a unit suffix", self.0)
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut units = System::InchPound;
            let mut values: [Option<T>; N] = std::array::from_fn(|_| None);
            while let Some(key) = map.next_key::<String>()? {
                let at = System::split_torque_name(&key).and_then(|(stem, system)| {
                    Some((self.0.iter().position(|s| *s == stem)?, system))
                });
                match at {
                    Some((k, system)) => {
                        units = system;
                        values[k] = Some(map.next_value()?);
                    }
                    None => {
                        map.next_value::<IgnoredAny>()?;
                    }
                }
            }
            Ok((units, values))
        }
    }
    deserializer.deserialize_map(Keys(stems, PhantomData))
}
