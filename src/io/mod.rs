//! Small file readers that are not bags.

pub mod pointfile;
