//! Column names of the three highD files and of the stores ingest writes: the one source of truth.

/// Columns of `NN_recordingMeta.csv`, in file order.
pub const RECORDING_META: [&str; 15] = [
    "id",
    "frameRate",
    "locationId",
    "speedLimit",
    "month",
    "weekDay",
    "startTime",
    "duration",
    "totalDrivenDistance",
    "totalDrivenTime",
    "numVehicles",
    "numCars",
    "numTrucks",
    "upperLaneMarkings",
    "lowerLaneMarkings",
];

/// Columns of `NN_tracksMeta.csv`, in file order.
pub const TRACKS_META: [&str; 16] = [
    "id",
    "width",
    "height",
    "initialFrame",
    "finalFrame",
    "numFrames",
    "class",
    "drivingDirection",
    "traveledDistance",
    "minXVelocity",
    "maxXVelocity",
    "meanXVelocity",
    "minDHW",
    "minTHW",
    "minTTC",
    "numLaneChanges",
];

/// Columns of `NN_tracks.csv`, in file order.
pub const TRACKS: [&str; 25] = [
    "frame",
    "id",
    "x",
    "y",
    "width",
    "height",
    "xVelocity",
    "yVelocity",
    "xAcceleration",
    "yAcceleration",
    "frontSightDistance",
    "backSightDistance",
    "dhw",
    "thw",
    "ttc",
    "precedingXVelocity",
    "precedingId",
    "followingId",
    "leftPrecedingId",
    "leftAlongsideId",
    "leftFollowingId",
    "rightPrecedingId",
    "rightAlongsideId",
    "rightFollowingId",
    "laneId",
];

/// Index in [`TRACKS`] of the integer columns (the rest are floats).
pub const TRACKS_INT: [usize; 11] = [0, 1, 16, 17, 18, 19, 20, 21, 22, 23, 24];
/// Index in [`TRACKS`] of the float columns.
pub const TRACKS_FLOAT: [usize; 14] = [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];
/// Index in [`TRACKS`] of the seven neighbour id columns.
pub const TRACKS_NEIGHBOURS: [usize; 8] = [16, 17, 18, 19, 20, 21, 22, 23];

/// Road-frame columns ingest adds to the `tracks` store (SPEC §1), after the raw ones.
pub const ROAD_FRAME: [&str; 7] = ["t", "s", "l", "v_lon", "v_lat", "a_lon", "a_lat"];

/// Name of the recording id column every store carries first.
pub const RECORDING_ID: &str = "recording_id";
/// Lane index from the right of the carriageway (1 = rightmost), null if the laneId is out of range.
pub const LANE_FROM_RIGHT: &str = "lane_from_right";
/// True when the row's lane is an acceleration lane (SPEC §2).
pub const ACCELERATION_LANE: &str = "acceleration_lane";

/// Store (table) names written by ingest.
pub mod tables {
    pub use dlc_core::tables::{RECORDINGS, TRACKS, TRACKS_META};
}
