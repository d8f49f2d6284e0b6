//! The paper's original and robust vector-field controllers (SPEC §4).
//!
//! - [`smooth`]: δ, σ, s, sat and their derivatives.

pub mod smooth;

pub use smooth::{ddelta, delta, ds, dsigma, s, sat, sigma};
