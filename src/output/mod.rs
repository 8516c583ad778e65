//! Output writers used by `mmslam run` and `mmslam eval`: TUM trajectories, binary PLY and
//! LAS 1.4 / LAZ maps. Every file goes through [`atomic`] (temporary file + rename), and every
//! writer is deterministic: the same input gives the same bytes.

pub mod atomic;
