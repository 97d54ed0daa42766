//! The SCORES networks (to be written).
