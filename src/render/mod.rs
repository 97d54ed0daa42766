//! Pictures of shapes (to be written).
