//! Evaluation: the StructMerge benchmark, ablations, baselines and plausibility measures.

pub mod cross;
pub mod experiment;
pub mod merge;
pub mod plausibility;
pub mod scorecard;
pub mod structmerge;
