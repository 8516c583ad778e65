//! Feature classes (the paper's F_P, F_El and F_Eb, section III-C.1).

use serde::{Deserialize, Serialize};

/// What a feature point is. Edges (`F_E`) are `Line` and `Break` together.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureLabel {
    /// On a locally planar surface (`F_P`).
    Plane,
    /// Where two planes meet (`F_El`): a bend between two straight arms along the channel.
    Line,
    /// Where a plane ends next to a depth jump (`F_Eb`), on the near side only.
    Break,
}

impl FeatureLabel {
    /// Edges in the paper's sense: lines and breaks.
    pub fn is_edge(self) -> bool {
        matches!(self, FeatureLabel::Line | FeatureLabel::Break)
    }
}
