//! One test per validation error kind of the highD reader, each asserting the file, line and column (or
//! track/frame) the message names; plus lenient mode and the multi-range line numbering.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use dlc_highd::fixture::{FixtureRecording, two_recordings};
use dlc_highd::{IngestOptions, discover, ingest};

fn run(dir: &Path, lenient: bool) -> Result<dlc_highd::IngestReport, String> {
    let recs = discover(dir, None).map_err(|e| e.to_string())?;
    let store = dir.join("store");
    ingest(&recs, &store, &IngestOptions { lenient, ..Default::default() }, &|_| {})
        .map_err(|e| e.to_string())
}

/// Writes the fixture, with `edit` applied to (recordingMeta, tracksMeta, tracks) of recording 1.
fn with_edit(
    edit: impl FnOnce(&mut String, &mut String, &mut String),
) -> (tempfile::TempDir, FixtureRecording) {
    let dir = tempfile::tempdir().unwrap();
    let recs = two_recordings();
    let r = recs[0].clone();
    let (mut rm, mut tm, mut tr) = (r.recording_meta_csv(), r.tracks_meta_csv(), r.tracks_csv());
    edit(&mut rm, &mut tm, &mut tr);
    r.write_texts(dir.path(), &rm, &tm, &tr).unwrap();
    (dir, r)
}

/// Replaces field `col` (0-based) of 1-based line `line` of `text`.
fn set_field(text: &mut String, line: usize, col: usize, value: &str) {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut fields: Vec<String> = lines[line - 1].split(',').map(str::to_string).collect();
    fields[col] = value.to_string();
    lines[line - 1] = fields.join(",");
    *text = lines.join("\n") + "\n";
}

fn expect_err(dir: &Path, needles: &[&str]) -> String {
    let e = run(dir, false).expect_err("ingest must fail");
    for n in needles {
        assert!(e.contains(n), "error {e:?} should contain {n:?}");
    }
    e
}

#[test]
fn the_clean_fixture_ingests_without_warnings() {
    let dir = tempfile::tempdir().unwrap();
    for r in two_recordings() {
        r.write(dir.path()).unwrap();
    }
    let rep = run(dir.path(), false).unwrap();
    assert_eq!(rep.recordings.len(), 2);
    assert_eq!(rep.warnings(), 0);
    let rows: usize = two_recordings().iter().flat_map(|r| r.tracks.iter().map(|t| t.rows.len())).sum();
    assert_eq!(rep.recordings.iter().map(|r| r.rows).sum::<u64>(), rows as u64);
}

#[test]
fn missing_header_column() {
    let (d, _) = with_edit(|_, _, tr| *tr = tr.replacen("xVelocity", "xVel", 1));
    expect_err(d.path(), &["01_tracks.csv:1:", "header has no column `xVelocity`"]);
}

#[test]
fn extra_trailing_columns_are_ignored() {
    let (d, _) = with_edit(|_, tm, tr| {
        *tr = tr.lines().map(|l| format!("{l},extra\n")).collect();
        *tm = tm.lines().map(|l| format!("{l},9\n")).collect();
    });
    assert_eq!(run(d.path(), false).unwrap().warnings(), 0);
}

#[test]
fn wrong_field_count() {
    let (d, _) = with_edit(|_, _, tr| {
        let mut lines: Vec<&str> = tr.lines().collect();
        let short = lines[4].rsplit_once(',').unwrap().0.to_string();
        lines[4] = &short;
        *tr = lines.join("\n") + "\n";
    });
    expect_err(d.path(), &["01_tracks.csv:5:", "expected 25 fields", "found 24"]);
}

#[test]
fn integer_column_with_text() {
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 7, 0, "7x"));
    expect_err(d.path(), &["01_tracks.csv:7:1:", "column frame", "expected an integer", "\"7x\""]);
}

#[test]
fn non_finite_number() {
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 9, 3, "NaN"));
    expect_err(d.path(), &["01_tracks.csv:9:4:", "column y", "expected a finite number", "\"NaN\""]);
}

#[test]
fn num_frames_inconsistent_with_first_and_last_frame() {
    let (d, _) = with_edit(|_, tm, _| set_field(tm, 3, 5, "199"));
    expect_err(d.path(), &["01_tracksMeta.csv:3:6", "track 2", "numFrames", "found 199"]);
}

#[test]
fn row_count_differs_from_num_frames() {
    // Drop the last row of track 1 (line 201) and shorten its span: rows 199 vs numFrames 200.
    let (d, _) = with_edit(|_, tm, tr| {
        let mut lines: Vec<&str> = tr.lines().collect();
        lines.remove(200);
        *tr = lines.join("\n") + "\n";
        let _ = tm;
    });
    expect_err(d.path(), &["01_tracks.csv", "track 1", "expected numFrames = 200 rows", "found 199"]);
}

#[test]
fn duplicated_frame() {
    let (d, _) = with_edit(|_, _, tr| {
        let mut lines: Vec<String> = tr.lines().map(str::to_string).collect();
        lines[10] = lines[9].clone(); // line 11 repeats frame 9 of track 1
        *tr = lines.join("\n") + "\n";
    });
    expect_err(d.path(), &["01_tracks.csv:11:1", "track 1, frame 9", "occurs twice"]);
}

#[test]
fn frame_outside_the_track_span() {
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 3, 0, "900"));
    expect_err(d.path(), &["01_tracks.csv:3:1", "frame 900", "initialFrame..finalFrame = 1..200"]);
}

#[test]
fn track_missing_from_tracks_meta() {
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 4, 1, "77"));
    expect_err(d.path(), &["01_tracks.csv:4:2", "track 77", "not listed in tracksMeta"]);
}

#[test]
fn neighbour_not_present_in_that_frame() {
    // Track 3 (direction 1) starts at frame 20; name it as precedingId of track 1 in frame 2 (line 3).
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 3, 16, "3"));
    expect_err(d.path(), &["01_tracks.csv:3:17", "column precedingId", "found 3", "its frames are 20..169"]);
}

#[test]
fn lane_outside_its_carriageway() {
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 6, 24, "9"));
    expect_err(
        d.path(),
        &["01_tracks.csv:6:25", "column laneId", "expected a laneId in 5..6 (driving direction 2), found 9"],
    );
}

#[test]
fn class_must_be_car_or_truck() {
    let (d, _) = with_edit(|_, tm, _| set_field(tm, 2, 6, "car"));
    expect_err(d.path(), &["01_tracksMeta.csv:2:7", "column class", "expected Car or Truck", "\"car\""]);
}

#[test]
fn driving_direction_must_be_1_or_2() {
    let (d, _) = with_edit(|_, tm, _| set_field(tm, 4, 7, "3"));
    expect_err(d.path(), &["01_tracksMeta.csv:4:8", "drivingDirection 1 or 2", "\"3\""]);
}

#[test]
fn frame_rate_must_be_positive() {
    let (d, _) = with_edit(|rm, _, _| set_field(rm, 2, 1, "0"));
    expect_err(d.path(), &["01_recordingMeta.csv:2:2", "column frameRate", "frame rate > 0"]);
}

#[test]
fn num_lane_changes_must_match_lane_switches() {
    let (d, _) = with_edit(|_, tm, _| set_field(tm, 3, 15, "0"));
    expect_err(d.path(), &["01_tracks.csv", "track 2", "numLaneChanges = 0", "found 1 laneId switches"]);
}

#[test]
fn month_is_text_and_exponents_are_accepted() {
    let (d, r) = with_edit(|_, _, _| {});
    assert!(
        r.recording_meta_csv().contains("09.2017") && r.recording_meta_csv().contains("e+0"),
        "fixture uses both"
    );
    run(d.path(), false).unwrap();
    let store = dlc_store::Store::open_read(d.path().join("store")).unwrap();
    let files = store.partition_files("recordings", "01").unwrap();
    let b = dlc_store::read_parquet_file(&files[0]).unwrap();
    let month = b[0].column_by_name("month").unwrap();
    let month = month.as_any().downcast_ref::<arrow::array::StringArray>().unwrap();
    assert_eq!(month.value(0), "09.2017");
}

#[test]
fn lenient_counts_consistency_issues_but_not_parse_errors() {
    let (d, _) = with_edit(|_, tm, tr| {
        set_field(tm, 3, 15, "0"); // numLaneChanges
        set_field(tr, 6, 24, "9"); // laneId out of range
        set_field(tr, 7, 24, "9");
    });
    let rep = run(d.path(), true).unwrap();
    let w = &rep.recordings[0].warnings;
    assert_eq!(w.get(&dlc_highd::IssueKind::LaneOutOfRange), Some(&2));
    // Track 2 (tracksMeta edited) and track 1 (its two edited laneIds add two switches).
    assert_eq!(w.get(&dlc_highd::IssueKind::NumLaneChanges), Some(&2));
    assert!(
        rep.recordings[0].warning_examples[0].contains("01_tracks.csv:6:25"),
        "{:?}",
        rep.recordings[0].warning_examples
    );
    // A parse error stays an error.
    let (d, _) = with_edit(|_, _, tr| set_field(tr, 9, 3, "abc"));
    assert!(run(d.path(), true).unwrap_err().contains("01_tracks.csv:9:4"));
}

#[test]
fn line_numbers_are_exact_when_the_file_is_read_in_parallel_ranges() {
    // One long track (about 9 MB of rows), so the file is cut into several ranges; corrupt a row far into
    // the second half and check the reported line.
    let dir = tempfile::tempdir().unwrap();
    let mut r = FixtureRecording::new(1, 2, false);
    r.add_car(2, 5, 1, 100_000, 0.0, 30.0, None);
    let mut tr = r.tracks_csv();
    let target = 91_234;
    set_field(&mut tr, target, 7, "bad");
    assert!(tr.len() > 8 << 20, "file must span several ranges, is {} bytes", tr.len());
    r.write_texts(dir.path(), &r.recording_meta_csv(), &r.tracks_meta_csv(), &tr).unwrap();
    let e = run(dir.path(), false).unwrap_err();
    assert!(e.contains(&format!("01_tracks.csv:{target}:8:")), "{e}");
}
