//! `dlc ingest` end to end: fixtures in, stores out; incremental runs; bad input; interrupted runs.

use std::time::{Duration, Instant};

use crate::util::{csv_rows, fails, ingested_fixture, ok, s, write_fixture};

#[test]
fn ingest_then_rerun_is_incremental_and_force_reingests() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    let store = d.path().join("store");
    write_fixture(&data);
    let out = ok(&["ingest", s(&data), "--store", s(&store)]);
    assert!(out.contains("2 recordings: 2 ingested"), "{out}");
    let manifest = std::fs::read(store.join("manifest.json")).unwrap();
    let out = ok(&["ingest", s(&data), "--store", s(&store)]);
    assert!(out.contains("0 ingested") && out.contains("2 unchanged"), "{out}");
    assert_eq!(
        std::fs::read(store.join("manifest.json")).unwrap(),
        manifest,
        "an unchanged run rewrites nothing"
    );
    // Change one source file: only that recording is ingested again.
    let mut r2 = dlc_highd::fixture::two_recordings().remove(1);
    r2.tracks[0].rows[0].ax = 0.125;
    r2.write(&data).unwrap();
    let out = ok(&["ingest", s(&data), "--store", s(&store)]);
    assert!(out.contains("1 ingested") && out.contains("1 unchanged"), "{out}");
    let out = ok(&["ingest", s(&data), "--store", s(&store), "--force", "--recordings", "1"]);
    assert!(out.contains("1 recordings: 1 ingested"), "{out}");
}

#[test]
fn bad_input_fails_with_location_and_leaves_the_store_unchanged() {
    let (_d, data, store) = ingested_fixture();
    let before = ok(&[
        "sql",
        "--store",
        s(&store),
        "--format",
        "csv",
        "SELECT COUNT(*) AS n, SUM(x) AS sx FROM tracks",
    ]);
    let manifest = std::fs::read(store.join("manifest.json")).unwrap();
    // Corrupt recording 2's tracks file at line 40, column 3 (x).
    let p = data.join("02_tracks.csv");
    let text = std::fs::read_to_string(&p).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut f: Vec<&str> = lines[39].split(',').collect();
    f[2] = "12,5";
    lines[39] = f.join(",");
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    let out = fails(&["ingest", s(&data), "--store", s(&store), "--force"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("02_tracks.csv:40:"), "{err}");
    assert!(err.contains("expected 25 fields"), "{err}");
    assert_eq!(out.status.code(), Some(1));
    // Recording 2's old partition is still what the manifest names; SQL sees the old data.
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("manifest.json")).unwrap()).unwrap();
    let old: serde_json::Value = serde_json::from_slice(&manifest).unwrap();
    assert_eq!(m["tables"]["tracks"]["partitions"]["02"], old["tables"]["tracks"]["partitions"]["02"]);
    let after = ok(&[
        "sql",
        "--store",
        s(&store),
        "--format",
        "csv",
        "SELECT COUNT(*) AS n, SUM(x) AS sx FROM tracks",
    ]);
    assert_eq!(before, after);
    let leftovers: Vec<_> =
        std::fs::read_dir(store.join(".tmp")).map(|r| r.flatten().collect()).unwrap_or_default();
    assert!(leftovers.is_empty(), "temporary files removed or never renamed: {leftovers:?}");
}

#[test]
fn a_killed_ingest_leaves_the_previous_store_readable() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    let store = d.path().join("store");
    dlc_bench::synth::write_recording(&data, 1, 120_000_000).unwrap();
    ok(&["ingest", s(&data), "--store", s(&store)]);
    let before = ok(&[
        "sql",
        "--store",
        s(&store),
        "--format",
        "csv",
        "SELECT COUNT(*) AS n, SUM(frame) AS f FROM tracks",
    ]);
    let manifest = std::fs::read(store.join("manifest.json")).unwrap();
    let mut child =
        crate::util::dlc().args(["ingest", s(&data), "--store", s(&store), "--force"]).spawn().unwrap();
    // Kill it once it has started writing parts.
    let start = Instant::now();
    loop {
        let writing =
            std::fs::read_dir(store.join(".tmp")).map(|r| r.flatten().next().is_some()).unwrap_or(false);
        if writing || start.elapsed() > Duration::from_secs(20) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run was killed before it finished");
    assert_eq!(std::fs::read(store.join("manifest.json")).unwrap(), manifest);
    let after = ok(&[
        "sql",
        "--store",
        s(&store),
        "--format",
        "csv",
        "SELECT COUNT(*) AS n, SUM(frame) AS f FROM tracks",
    ]);
    assert_eq!(before, after);
    // The next run cleans up and succeeds.
    ok(&["ingest", s(&data), "--store", s(&store), "--force"]);
    assert_eq!(
        ok(&[
            "sql",
            "--store",
            s(&store),
            "--format",
            "csv",
            "SELECT COUNT(*) AS n, SUM(frame) AS f FROM tracks"
        ]),
        before
    );
}

#[test]
fn missing_file_and_bad_selection_are_clear_errors() {
    let d = tempfile::tempdir().unwrap();
    let data = d.path().join("data");
    write_fixture(&data);
    std::fs::remove_file(data.join("02_tracksMeta.csv")).unwrap();
    let out = fails(&["ingest", s(&data), "--store", s(&d.path().join("st"))]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("recording 2") && err.contains("02_tracksMeta.csv is missing"), "{err}");
    let out = fails(&["ingest", s(&data), "--store", s(&d.path().join("st")), "--recordings", "1-x"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"x\""));
}

#[test]
fn road_frame_columns_follow_the_spec_in_both_directions() {
    let (_d, _data, store) = ingested_fixture();
    // Recording 1: track 2 (direction 2) and track 3 (direction 1) both change to their left.
    for (track, dir) in [(2, 2), (3, 1)] {
        let q = format!(
            "SELECT MIN(t.v_lat), MAX(t.v_lat), MIN(t.v_lon), MIN(t.lane_from_right), MAX(t.lane_from_right), \
             MIN(m.drivingDirection) FROM tracks t JOIN tracks_meta m \
             ON t.recording_id = m.recording_id AND t.id = m.id WHERE t.recording_id = 1 AND t.id = {track}"
        );
        let r = &csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", &q]))[0];
        let f = |i: usize| r[i].parse::<f64>().unwrap();
        assert!(f(0) >= 0.0 && f(1) > 0.5, "moving left means v_lat > 0 (track {track}): {r:?}");
        assert!(f(2) > 0.0, "v_lon positive in the direction of travel");
        assert_eq!((f(3), f(4)), (1.0, 2.0), "from the rightmost lane to the next one");
        assert_eq!(f(5), dir as f64);
    }
    // s grows along travel and l is the front centre's lateral position.
    let q =
        "SELECT id, frame, x, y, width, height, s, l FROM tracks WHERE recording_id = 1 ORDER BY id, frame";
    let rows = csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", q]));
    for r in &rows {
        let v: Vec<f64> = r.iter().map(|x| x.parse().unwrap()).collect();
        let (id, x, y, w, h, sv, lv) = (v[0], v[2], v[3], v[4], v[5], v[6], v[7]);
        if id == 3.0 {
            assert_eq!((sv, lv), (-x, y + h / 2.0));
        } else {
            assert_eq!((sv, lv), (x + w, -(y + h / 2.0)));
        }
    }
    // The merge layout flags its acceleration lane.
    let q = "SELECT laneId, BOOL_OR(acceleration_lane) AS acc FROM tracks WHERE recording_id = 2 GROUP BY laneId ORDER BY laneId";
    let rows = csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", q]));
    for r in rows {
        assert_eq!(r[1] == "true", r[0] == "2", "only lane 2 is an acceleration lane: {r:?}");
    }
}
