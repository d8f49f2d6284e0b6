//! Exactly two numbers per `[x, y]` (waypoints, start positions, half-width knots): serde's
//! fixed-size arrays would silently drop a third number.

use serde::{Deserialize, Deserializer};

fn pairs_of<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
    let raw = Vec::<Vec<f64>>::deserialize(d)?;
    raw.into_iter()
        .enumerate()
        .map(|(i, v)| match v[..] {
            [x, y] => Ok([x, y]),
            _ => Err(serde::de::Error::custom(format!("entry {i}: expected 2 numbers [x, y], got {}", v.len()))),
        })
        .collect()
}

/// `Vec<[f64; 2]>`, each entry exactly two numbers.
pub fn exact<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
    pairs_of(d)
}

/// `Option<Vec<[f64; 2]>>`, each entry exactly two numbers.
pub fn exact_opt<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<[f64; 2]>>, D::Error> {
    pairs_of(d).map(Some)
}
