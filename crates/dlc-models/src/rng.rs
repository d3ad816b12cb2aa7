//! The seeded generator of splits, shuffles and initial weights: dlc's one [`SplitMix64`], from `dlc-core`
//! (the same stream as the report's bootstrap).

pub use dlc_core::SplitMix64;
