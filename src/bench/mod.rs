//! Evaluation: the StructMerge benchmark, ablations, baselines and plausibility measures.

pub mod structmerge;
