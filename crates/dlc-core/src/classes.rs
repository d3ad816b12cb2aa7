//! The three decisions every model predicts and every report counts: 0 keep, 1 left, 2 right.

/// Number of classes.
pub const N_CLASSES: usize = 3;
/// Class names by label.
pub const CLASS_NAMES: [&str; N_CLASSES] = ["keep", "left", "right"];
/// Label of lane keeping.
pub const KEEP: u8 = 0;
/// Label of a lane change to the left (in the direction of travel).
pub const LEFT: u8 = 1;
/// Label of a lane change to the right.
pub const RIGHT: u8 = 2;
