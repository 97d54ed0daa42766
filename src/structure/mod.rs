//! Part structures: shapes, parts and their binary hierarchies (plain Rust, no tensors).

pub mod builder;
pub mod hierarchy;
pub mod induced;
pub mod shape;
pub mod summary;
pub mod synthetic;

pub use hierarchy::{Hierarchy, Node, NodeId, NodeType};
pub use induced::induced_hierarchy;
pub use shape::{Part, PlacedBox, Provenance, Shape};
pub use summary::Summary;
