//! `dlc export` end to end: Parquet, CSV and npz exports of the features and cases tables hold exactly the
//! rows `dlc sql` returns over the same table (never uncommitted files beside them), with list columns
//! flattened in CSV and 2-D in npz; the npz is read back by a zip/npy parser here and, when available, by numpy.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::sql::{manifest_rows, simulated_store};
use crate::util::{fails, ok, s};

/// A labelled store with features, from one short simulated recording.
fn features_store(dir: &Path) -> PathBuf {
    let store = simulated_store(dir, 1, 120);
    ok(&["label", "--store", s(&store)]);
    ok(&["features", "--store", s(&store)]);
    store
}

/// `dlc sql --format json` rows, by case id.
fn sql_rows(store: &Path, q: &str) -> BTreeMap<i64, serde_json::Value> {
    ok(&["sql", "--store", s(store), "--format", "json", q])
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (v["case_id"].as_i64().unwrap(), v)
        })
        .collect()
}

/// One array of an npz file.
#[derive(Debug)]
struct Npy {
    descr: String,
    shape: Vec<usize>,
    data: Vec<u8>,
}

/// CRC-32 (IEEE), bit by bit.
fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in data {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0xEDB8_8320 } else { c >> 1 };
        }
    }
    !c
}

/// Parses a zip of stored entries (walking the local headers) and the `.npy` v1.0 arrays in it.
fn read_npz(path: &Path) -> BTreeMap<String, Npy> {
    let bytes = std::fs::read(path).unwrap();
    let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]) as usize;
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
    let mut out = BTreeMap::new();
    let mut i = 0;
    while u32_at(i) == 0x0403_4b50 {
        assert_eq!(u16_at(i + 8), 0, "stored entries");
        let (crc, size) = (u32_at(i + 14), u32_at(i + 18) as usize);
        let (name_len, extra_len) = (u16_at(i + 26), u16_at(i + 28));
        let name = String::from_utf8(bytes[i + 30..i + 30 + name_len].to_vec()).unwrap();
        let start = i + 30 + name_len + extra_len;
        let entry = &bytes[start..start + size];
        assert_eq!(crc32(entry), crc, "{name}: CRC");
        assert_eq!(&entry[..8], b"\x93NUMPY\x01\x00", "{name}");
        let hlen = u16::from_le_bytes([entry[8], entry[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0, "{name}: data aligned");
        let header = std::str::from_utf8(&entry[10..10 + hlen]).unwrap();
        let descr = header.split("'descr': '").nth(1).unwrap().split('\'').next().unwrap().to_string();
        assert!(header.contains("'fortran_order': False"), "{header}");
        let shape = header.split("'shape': (").nth(1).unwrap().split(')').next().unwrap();
        let shape: Vec<usize> =
            shape.split(',').filter(|x| !x.trim().is_empty()).map(|x| x.trim().parse().unwrap()).collect();
        out.insert(
            name.trim_end_matches(".npy").to_string(),
            Npy { descr, shape, data: entry[10 + hlen..].to_vec() },
        );
        i = start + size;
    }
    assert_eq!(u32_at(i), 0x0201_4b50, "central directory after the entries");
    out
}

fn f32s(a: &Npy) -> Vec<f32> {
    assert_eq!(a.descr, "<f4");
    a.data.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect()
}

fn i64s(a: &Npy) -> Vec<i64> {
    assert_eq!(a.descr, "<i8");
    a.data.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect()
}

#[test]
fn exports_hold_exactly_the_rows_dlc_sql_returns() {
    let d = tempfile::tempdir().unwrap();
    let store = features_store(d.path());
    // A stale file beside the committed ones (a folder glob would read it): exports must ignore it.
    let part = dlc_store::Store::open_read(&store).unwrap().table_files("features").unwrap()[0].clone();
    std::fs::copy(&part, store.join("features/01.g999.part-0000.parquet")).unwrap();
    let want = sql_rows(&store, "SELECT * FROM features");
    let n = manifest_rows(&store, "features");
    assert_eq!(want.len() as u64, n);
    assert!(n > 100, "{n} cases");
    let ids: Vec<i64> = want.keys().copied().collect();
    let probe = [ids[0], ids[ids.len() / 2], ids[ids.len() - 1]];
    let out = d.path().join("out");

    // CSV: one header with the lists flattened, every row, the same values.
    let csv = out.join("features.csv");
    let said =
        ok(&["export", "--store", s(&store), "--table", "features", "--format", "csv", "--out", s(&csv)]);
    assert!(said.contains(&format!("{n} rows")), "{said}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col =
        |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name}: {header:?}"));
    for name in ["case_id", "label", "dop_0", "dop_447", "factors_0", "factors_9", "mask_0", "mask_6"] {
        col(name);
    }
    assert!(!header.contains(&"dop") && !header.contains(&"dop_448"));
    assert_eq!(header.len(), 6 + 448 + 10 + 7 + 7, "{header:?}");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, n);
    for r in &rows {
        let id: i64 = r[col("case_id")].parse().unwrap();
        if !probe.contains(&id) {
            continue;
        }
        let w = &want[&id];
        assert_eq!(r[col("label")], w["label"].to_string());
        for k in [0, 17, 447] {
            let got: f32 = r[col(&format!("dop_{k}"))].parse().unwrap();
            assert_eq!(got, w["dop"][k].as_f64().unwrap() as f32, "case {id} dop_{k}");
        }
        assert_eq!(r[col("mask_3")], w["mask"][3].to_string());
    }
    // --where: exactly the matching rows.
    let lc = out.join("lc.csv");
    ok(&[
        "export",
        "--store",
        s(&store),
        "--table",
        "features",
        "--format",
        "csv",
        "--out",
        s(&lc),
        "--where",
        "label <> 0",
    ]);
    let n_lc = sql_rows(&store, "SELECT case_id FROM features WHERE label <> 0").len();
    assert!(n_lc > 0);
    assert_eq!(std::fs::read_to_string(&lc).unwrap().lines().count(), n_lc + 1);

    // Parquet: the table's schema, every row.
    let pq = out.join("features.parquet");
    ok(&["export", "--store", s(&store), "--table", "features", "--format", "parquet", "--out", s(&pq)]);
    let got = dlc_store::read_parquet_file(&pq).unwrap();
    assert_eq!(got.iter().map(|b| b.num_rows() as u64).sum::<u64>(), n);
    assert_eq!(dlc_store::parquet_schema(&pq).unwrap(), dlc_store::parquet_schema(&part).unwrap());

    // npz: one array per column, lists 2-D, values as in SQL.
    let npz = out.join("features.npz");
    ok(&["export", "--store", s(&store), "--table", "features", "--format", "npz", "--out", s(&npz)]);
    let arrays = read_npz(&npz);
    let names: Vec<&str> = arrays.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "case_id",
            "dop",
            "factors",
            "label",
            "mask",
            "neighbour_ids",
            "recording_id",
            "track_id",
            "window_end_frame",
            "window_start_frame"
        ]
    );
    assert_eq!(arrays["dop"].shape, [n as usize, 448]);
    assert_eq!(arrays["mask"].shape, [n as usize, 7]);
    assert_eq!(arrays["mask"].descr, "|b1");
    assert_eq!(arrays["case_id"].shape, [n as usize]);
    let case_ids = i64s(&arrays["case_id"]);
    let dop = f32s(&arrays["dop"]);
    for (row, id) in case_ids.iter().enumerate() {
        if probe.contains(id) {
            for k in [0, 200, 447] {
                assert_eq!(dop[row * 448 + k], want[id]["dop"][k].as_f64().unwrap() as f32, "case {id}");
            }
            assert_eq!(arrays["mask"].data[row * 7 + 2] == 1, want[id]["mask"][2].as_bool().unwrap());
        }
    }
    let mut sorted = case_ids.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, ids, "every case once");
    numpy_check(&npz, n);
    // Nothing left beside the outputs.
    let mut left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, ["features.csv", "features.npz", "features.parquet", "lc.csv"]);
}

/// Loads the npz with numpy when a Python with numpy is at hand (`DLC_PYTHON`, else `python3`).
fn numpy_check(npz: &Path, n: u64) {
    let python = std::env::var("DLC_PYTHON").unwrap_or_else(|_| "python3".into());
    let has_numpy = std::process::Command::new(&python)
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_numpy {
        println!("skipped the numpy check: {python} cannot import numpy (set DLC_PYTHON)");
        return;
    }
    let script = format!(
        "import numpy as np, zipfile\nassert zipfile.ZipFile({p:?}).testzip() is None\nz = np.load({p:?})\n\
         assert z['dop'].shape == ({n}, 448) and z['dop'].dtype == np.float32, z['dop'].shape\n\
         assert z['mask'].dtype == np.bool_ and z['case_id'].dtype == np.int64\nprint('numpy ok')\n",
        p = npz.to_str().unwrap()
    );
    let out = std::process::Command::new(&python).args(["-c", &script]).output().unwrap();
    assert!(out.status.success(), "numpy: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn npz_marks_nulls_and_holds_text_and_refuses_variable_lists() {
    let d = tempfile::tempdir().unwrap();
    let store = features_store(d.path());
    let out = d.path().join("out");
    // cases: event_id is null for lane keeping.
    let npz = out.join("cases.npz");
    ok(&["export", "--store", s(&store), "--table", "cases", "--format", "npz", "--out", s(&npz)]);
    let a = read_npz(&npz);
    let keep = sql_rows(&store, "SELECT case_id FROM cases WHERE event_id IS NULL").len();
    let nulls = &a["event_id_null"];
    assert_eq!(nulls.descr, "|b1");
    assert_eq!(nulls.data.iter().filter(|&&b| b == 1).count(), keep);
    let event_ids = i64s(&a["event_id"]);
    assert!(event_ids.iter().zip(&nulls.data).all(|(e, &null)| null == 0 || *e == 0), "zero under nulls");
    assert!(!a.contains_key("case_id_null"), "only columns with nulls get a mask");
    // events: text columns as fixed-width unicode.
    let npz = out.join("events.npz");
    ok(&["export", "--store", s(&store), "--table", "events", "--format", "npz", "--out", s(&npz)]);
    let a = read_npz(&npz);
    let kind = &a["kind"];
    assert_eq!(kind.descr, "<U3");
    let first: String = kind.data[..12]
        .chunks_exact(4)
        .map(|c| char::from_u32(u32::from_le_bytes(c.try_into().unwrap())).unwrap())
        .collect();
    assert!(first == "DLC" || first == "MLC", "{first}");
    // recordings hold variable-length lists: npz refuses them by name, and leaves no file.
    let bad = out.join("recordings.npz");
    let e = fails(&[
        "export",
        "--store",
        s(&store),
        "--table",
        "recordings",
        "--format",
        "npz",
        "--out",
        s(&bad),
    ]);
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(err.contains("upperLaneMarkings") && err.contains("parquet"), "{err}");
    assert!(!bad.exists());
    let e = fails(&["export", "--store", s(&store), "--table", "nope", "--format", "csv", "--out", s(&bad)]);
    assert!(String::from_utf8_lossy(&e.stderr).contains("tables present: cases"), "names the tables");
    let leftovers: Vec<_> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 2, "{leftovers:?}");
}
