//! Evaluation: the StructMerge benchmark, ablations, baselines and plausibility measures.

pub mod experiment;
pub mod merge;
pub mod plausibility;
pub mod structmerge;
