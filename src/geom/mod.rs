//! Geometry foundations: poses named `a_from_b`, SO(3)/SE(3) Lie helpers, points.

pub mod lie;
pub mod pose;

pub use pose::Pose;
