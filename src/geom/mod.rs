//! Geometry: oriented boxes, symmetry groups, meshes, fitting and contact queries.

pub mod contact;
pub mod fit;
pub mod mesh;
pub mod metrics;
pub mod noise;
pub mod obb;
pub mod support;
pub mod symmetry;

pub use mesh::Mesh;
pub use obb::{Obb, Vec3};
pub use symmetry::Symmetry;
