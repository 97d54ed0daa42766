//! Evaluation: the StructMerge benchmark, ablations, baselines and plausibility measures.

pub mod plausibility;
pub mod speed;
pub mod structmerge;
