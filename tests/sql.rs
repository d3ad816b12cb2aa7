//! `dlc sql` end to end: CSV → Parquet → DataFusion returns exactly the source values; formats.

use crate::util::{csv_rows, ingested_fixture, ok, s};

#[test]
fn csv_to_parquet_to_sql_round_trip_is_exact() {
    let (_d, _data, store) = ingested_fixture();
    for rec in dlc_highd::fixture::two_recordings() {
        let src = rec.tracks_csv();
        let header: Vec<&str> = src.lines().next().unwrap().split(',').collect();
        let q = format!(
            "SELECT {} FROM tracks WHERE recording_id = {} ORDER BY id, frame",
            header.join(", "),
            rec.id
        );
        let got = csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", &q]));
        let want: Vec<Vec<String>> =
            src.lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect();
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(&want) {
            for (i, (a, b)) in g.iter().zip(w).enumerate() {
                let (a, b): (f64, f64) = (a.parse().unwrap(), b.parse().unwrap());
                assert_eq!(a.to_bits(), b.to_bits(), "column {} differs: {g:?} vs {w:?}", header[i]);
            }
        }
        // tracksMeta too: class as text, frames as integers.
        let q = format!(
            "SELECT id, class, initialFrame, numFrames, numLaneChanges FROM tracks_meta WHERE recording_id = {} ORDER BY id",
            rec.id
        );
        let got = csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", &q]));
        for (g, t) in got.iter().zip(&rec.tracks) {
            assert_eq!(g[0], t.id.to_string());
            assert_eq!(g[1], t.class);
            assert_eq!(g[2], t.rows[0].frame.to_string());
            assert_eq!(g[3], t.rows.len().to_string());
        }
    }
}

#[test]
fn formats_and_example_queries() {
    let (_d, _data, store) = ingested_fixture();
    let q = "SELECT recording_id, SUM(numLaneChanges) AS lane_changes FROM tracks_meta GROUP BY recording_id ORDER BY recording_id";
    let table = ok(&["sql", "--store", s(&store), q]);
    assert!(table.contains("| recording_id | lane_changes |"), "{table}");
    let json = ok(&["sql", "--store", s(&store), "--format", "json", q]);
    let rows: Vec<serde_json::Value> = json.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(
        rows,
        vec![
            serde_json::json!({"recording_id": 1, "lane_changes": 2}),
            serde_json::json!({"recording_id": 2, "lane_changes": 1})
        ]
    );
    let q = "SELECT laneId, ROUND(AVG(v_lon) * 3.6, 1) AS kmh FROM tracks WHERE recording_id = 1 GROUP BY laneId ORDER BY laneId";
    let rows = csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", q]));
    assert_eq!(rows.len(), 4, "lanes 2, 3, 5, 6 are used: {rows:?}");
    let q = "SELECT upper_lane_ids, acceleration_lane_ids FROM recordings ORDER BY recording_id";
    let rows = ok(&["sql", "--store", s(&store), "--format", "json", q]);
    assert!(rows.contains("\"acceleration_lane_ids\":[2]"), "{rows}");
}

#[test]
fn unknown_table_and_bad_sql_fail_cleanly() {
    let (d, _data, store) = ingested_fixture();
    let out = crate::util::fails(&["sql", "--store", s(&store), "SELECT * FROM events"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("events"));
    let out = crate::util::fails(&["sql", "--store", s(&d.path().join("nope")), "SELECT 1"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a dlc store"));
}
