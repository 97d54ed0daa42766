//! Composition: parts of several shapes -> a plausible shape, by alternating hierarchy
//! inference and substructure adjustment under the learned substructure prior.

pub mod attach;
pub mod baseline;
pub mod edits;
pub mod energy;
pub mod init;
pub mod network;
pub mod optimize;
pub mod pipeline;
pub mod resample;
pub mod spec;

pub use init::{assemble, induced_hierarchy, Assembly, Source};
