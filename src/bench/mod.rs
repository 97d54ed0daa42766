//! Evaluation: the StructMerge benchmark, ablations, baselines, plausibility measures and speed.

pub mod assembly;
pub mod cross;
pub mod energy;
pub mod eval;
pub mod experiment;
pub mod merge;
pub mod plausibility;
pub mod scorecard;
pub mod speed;
pub mod structmerge;
pub mod suite;
