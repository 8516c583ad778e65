//! Small file readers that are not bags, and the temporary spill file for keyframe clouds.

pub mod pointfile;
pub mod spill;
