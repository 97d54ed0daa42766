//! Training stages (to be written).
