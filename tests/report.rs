//! The report of `dlc run` against the stores it came from: every confusion count and accuracy in
//! `metrics.json` and `report.md` is recomputed here from `predictions` ⋈ `cases` over SQL; the same config
//! and seed give the same stores and the same `metrics.json`, bit for bit.

use std::path::Path;

use crate::run::experiment;
use crate::util::{confusion_from_sql, csv_rows, ok, s};

/// The tiny experiment with figures on and the authors' selection tracked beside the honest one.
fn write_experiment(dir: &Path) -> std::path::PathBuf {
    let text = experiment(dir, "paper")
        .replace("figures = false", "figures = true")
        .replace("duration_s = 120", "duration_s = 420")
        .replace("split = \"random\"\n", "split = \"random\"\ntest_fraction = 0.3\n")
        .replace("epochs = 1\n", "epochs = 2\nalso_max_test_over_steps = true\neval_every_steps = 20\n");
    let exp = dir.join("tiny.toml");
    std::fs::write(&exp, text).unwrap();
    exp
}

#[test]
fn report_numbers_are_the_predictions_recomputed() {
    let d = tempfile::tempdir().unwrap();
    let exp = write_experiment(d.path());
    ok(&["run", s(&exp)]);
    let report = d.path().join("report");
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report.join("metrics.json")).unwrap()).unwrap();
    let from_sql = confusion_from_sql(&d.path().join("store"));
    let models = metrics["models"].as_array().unwrap();
    let lc_in_test: u64 = from_sql.values().next().unwrap()[1..].iter().flatten().sum();
    assert!(lc_in_test >= 3, "the test split needs lane changes for the impact check ({lc_in_test})");
    assert_eq!(models.len(), 3, "two models plus the max_test_over_steps twin: {models:?}");
    assert_eq!(from_sql.len(), 3);
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    for m in models {
        let key = (m["name"].as_str().unwrap().to_string(), m["selection"].as_str().unwrap().to_string());
        let counts = from_sql[&key];
        let json: [[u64; 3]; 3] = serde_json::from_value(m["metrics"]["confusion"].clone()).unwrap();
        assert_eq!(json, counts, "{key:?}");
        let n: u64 = counts.iter().flatten().sum();
        let correct: u64 = (0..3).map(|k| counts[k][k]).sum();
        let acc = correct as f64 / n as f64;
        assert!((m["metrics"]["accuracy"].as_f64().unwrap() - acc).abs() < 1e-12, "{key:?}");
        assert!(md.contains(&format!("{:.2}%", acc * 100.0)), "report.md lacks {key:?}'s accuracy {acc}");
        // The keep row of the confusion table, row-normalised.
        let keep_row = counts[0].iter().sum::<u64>() as f64;
        let keep_keep = format!("{:.2}%", counts[0][0] as f64 / keep_row * 100.0);
        assert!(md.contains(&keep_keep), "{key:?}: {keep_keep}");
        let ci = &m["ci"]["accuracy"];
        let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
        assert!(lo <= acc && acc <= hi, "{key:?}: {acc} outside [{lo}, {hi}]");
    }
    // The authors' selection is flagged wherever it appears and compared with the honest one.
    assert!(md.contains("max_test_over_steps") && md.contains('†'), "{md}");
    assert!(md.contains("Honest selection vs max_test_over_steps"));
    // The first screen: the first table is the summary, with the honest and the authors' selection.
    let first_table: Vec<&str> =
        md.lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|')).collect();
    assert!(first_table[0].contains("LC recall") && first_table.len() == 2 + 3, "{md}");
    assert!(first_table.iter().any(|l| l.contains("authors' max test")), "{md}");
    let tex = std::fs::read_to_string(report.join("tables.tex")).unwrap();
    assert!(
        tex.contains("\\toprule")
            && tex.contains("\\bottomrule")
            && tex.contains("max\\_test\\_over\\_steps"),
        "{tex}"
    );
    leak_probe_is_the_stores_recomputed(&d.path().join("store"), &md, &tex, &metrics);
    // Impact: every TN/FP case is a test lane-change case of the reference model.
    let q = "SELECT SUM(CASE WHEN p.predicted = 0 THEN 1 ELSE 0 END), SUM(CASE WHEN p.predicted <> 0 THEN 1 ELSE 0 END) \
             FROM predictions p JOIN cases c ON p.case_id = c.case_id \
             WHERE p.model = 'dsa_dlc_no_ds' AND p.selection = 'best_validation' AND c.label <> 0";
    let r = &csv_rows(&ok(&["sql", "--store", s(&d.path().join("store")), "--format", "csv", q]))[0];
    assert_eq!(metrics["impact"]["table"]["fp"]["cases"].to_string(), r[0]);
    assert_eq!(metrics["impact"]["table"]["tn"]["cases"].to_string(), r[1]);
    // Figures in both formats; the manifest names what produced the report.
    for stem in ["confusion-dsa_dlc_no_ds-best_validation", "training-curves", "trajectory-1"] {
        for ext in ["png", "svg"] {
            assert!(report.join("figures").join(format!("{stem}.{ext}")).is_file(), "{stem}.{ext}");
        }
    }
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["seed"], 5);
    assert_eq!(manifest["config"]["train"]["dsa"]["epochs"], 2);
    assert!(manifest["versions"]["burn"].is_string() && manifest["git_commit"].is_string());
    // The machine: its architecture and the SIMD features the matrix kernels choose between.
    assert_eq!(manifest["machine"]["arch"], std::env::consts::ARCH);
    assert!(manifest["machine"]["simd"].is_array(), "{}", manifest["machine"]);
    // And the order the network's products sum in (the same on every machine with this kernel).
    let products = &manifest["machine"]["products"];
    assert_eq!(products["kernel"], dlc_dsa::product_kernel(), "{products}");
    assert_eq!(products["depth_block"], dlc_dsa::DEPTH_BLOCK, "{products}");
    // The manifest's commit is the one the binary was built from, as `dlc --version` prints it with the
    // versions of the stack; in a git checkout it is the checkout's HEAD.
    let version = ok(&["--version"]);
    let commit = manifest["git_commit"].as_str().unwrap();
    assert!(version.contains(&format!("(commit {commit})")), "{version}");
    for name in ["arrow", "datafusion", "burn"] {
        let v = manifest["versions"][name].as_str().unwrap();
        assert!(version.contains(&format!("{name} {v}")), "{version}");
    }
    let head = std::process::Command::new("git")
        .args(["-C", env!("CARGO_MANIFEST_DIR"), "rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if let Some(head) = head {
        assert_eq!(commit.trim_end_matches("-dirty"), head, "built from this checkout");
    }
    assert!(manifest["inputs"]["recording 01"]["tracks"].as_str().unwrap().starts_with("xxh3-128:"));
    assert!(manifest["config_hash"].as_str().unwrap().starts_with("xxh3-128:"));
    let store = d.path().join("store");
    show_case_draws_a_trained_case(&store, d.path(), &md);
    // `dlc evaluate` reloads the saved model directories and reproduces the training run's predictions.
    let dump = || {
        let q = "SELECT model, selection, case_id, p_keep, p_left, p_right, predicted FROM predictions \
                 WHERE split = 'test' ORDER BY model, selection, case_id";
        ok(&["sql", "--store", s(&store), "--format", "csv", q])
    };
    let before = dump();
    let out = ok(&["evaluate", "--store", s(&store), "--cases", "test"]);
    assert!(out.contains("dsa_dlc_no_ds") && out.contains("max_test_over_steps"), "{out}");
    assert_eq!(before, dump(), "reloaded models predict what the trained ones did");
    let all = ok(&["evaluate", "--store", s(&store), "--cases", "all", "--model", "gap_acceptance"]);
    assert!(all.contains("gap_acceptance") && !all.contains("dsa_dlc_no_ds"), "{all}");
    let q = "SELECT COUNT(*) FROM predictions WHERE split = 'all' AND model = 'gap_acceptance'";
    let n = &csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", q]))[0][0];
    let cases =
        &csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", "SELECT COUNT(*) FROM cases"]))[0][0];
    assert_eq!(n, cases);
    // `dlc report` rebuilds the same metrics from the stores; after relabelling it refuses stale predictions.
    let again = d.path().join("again");
    ok(&["report", "--store", s(&store), "--out", s(&again), "--reference", "dsa_dlc_no_ds", "--no-figures"]);
    assert!(again.join("report.md").is_file());
    ok(&["label", "--store", s(&store), "--protocol", "authors"]);
    let err = crate::util::fails(&["report", "--store", s(&store), "--out", s(&again), "--no-figures"]);
    let err = String::from_utf8_lossy(&err.stderr);
    assert!(err.contains("re-run `dlc train`"), "{err}");
    assert!(again.join("report.md").is_file(), "a failed report leaves the previous one in place");
}

/// `dlc show case` on a lane-change case of the trained store: every panel of the PNG carries ink, the SVG
/// names the ego's neighbours by their DOP slots and the stored predictions, an unknown id is refused; the
/// report's gallery links figures that exist.
fn show_case_draws_a_trained_case(store: &Path, dir: &Path, md: &str) {
    let q = "SELECT c.case_id FROM cases c JOIN splits p ON c.case_id = p.case_id \
             WHERE c.label <> 0 AND p.split = 'test' ORDER BY c.case_id";
    let ids: Vec<i64> = csv_rows(&ok(&["sql", "--store", s(store), "--format", "csv", q]))
        .iter()
        .map(|r| r[0].parse().unwrap())
        .collect();
    let views = dlc_report::case_views(store, &ids).unwrap();
    let view = views.iter().max_by_key(|v| v.vehicles.len()).unwrap();
    assert!(view.vehicles.len() >= 3, "a lane change with at least two neighbours: {:?}", view.vehicles);
    let (png, svg) = (dir.join("case.png"), dir.join("case.svg"));
    let id = view.case_id.to_string();
    ok(&["show", "case", "--store", s(store), "--case", &id, "--out", s(&png)]);
    ok(&["show", "case", "--store", s(store), "--case", &id, "--out", s(&svg)]);
    let image = image::open(&png).unwrap().to_rgb8();
    let panels = dlc_report::case_panels(view);
    assert_eq!((image.width(), image.height()), panels.size);
    for (name, r) in [
        ("text", panels.text),
        ("road", panels.road),
        ("lateral", panels.lateral),
        ("velocity", panels.velocity),
        ("dop", panels.dop),
    ] {
        let mut colours = std::collections::BTreeSet::new();
        let mut ink = 0usize;
        for y in r.y..r.y + r.h {
            for x in r.x..r.x + r.w {
                let p = image.get_pixel(x, y).0;
                ink += usize::from(p != [255, 255, 255]);
                colours.insert(p);
            }
        }
        let area = (r.w * r.h) as usize;
        assert!(ink * 100 > area, "the {name} panel is nearly blank ({ink} of {area} pixels)");
        assert!(colours.len() > 8, "the {name} panel has {} colours", colours.len());
    }
    let text = std::fs::read_to_string(&svg).unwrap();
    let texts: Vec<&str> = text
        .split("<text ")
        .skip(1)
        .filter_map(|t| Some(t.split_once('>')?.1.split("</text>").next()?.trim()))
        .collect();
    for v in &view.vehicles {
        assert!(texts.contains(&v.slot), "the SVG does not name {} (vehicle {})", v.slot, v.id);
        if v.slot != "E" {
            assert!(text.contains(&format!("{} = vehicle {}", v.slot, v.id)), "{} {}", v.slot, v.id);
        }
    }
    assert!(texts.iter().any(|t| t.starts_with("dsa_dlc_no_ds [best_validation, test split]:")), "{texts:?}");
    let err = crate::util::fails(&["show", "case", "--store", s(store), "--case", "7", "--out", s(&png)]);
    let err = String::from_utf8_lossy(&err.stderr);
    assert!(err.contains("case 7 is not in the `cases` table"), "{err}");
    // The gallery: one figure per class and outcome present, each linked and written.
    assert!(md.contains("## Gallery"), "{md}");
    let links: Vec<&str> = md.lines().filter(|l| l.starts_with("![Case ")).collect();
    assert!(links.len() >= 2, "{md}");
    for l in links {
        let path = l.rsplit_once("](").unwrap().1.trim_end_matches(')');
        assert!(dir.join("report").join(path).is_file(), "{path}");
    }
}

/// The leak probe written by training (`models/leak_probe.json`: all 458 scalars, sorted) is in the report
/// (top five, the sentence, the LaTeX table, `metrics.json`), and the best ego scalar's train and test
/// balanced accuracies are its stump recomputed from `features` ⋈ `splits` over SQL.
fn leak_probe_is_the_stores_recomputed(store: &Path, md: &str, tex: &str, metrics: &serde_json::Value) {
    let probe: serde_json::Value =
        serde_json::from_slice(&std::fs::read(store.join("models/leak_probe.json")).unwrap()).unwrap();
    let results = probe["results"].as_array().unwrap();
    assert_eq!(results.len(), 458);
    // Undefined (null) accuracies sort last.
    let test_ba = |r: &serde_json::Value| r["test_balanced_accuracy"].as_f64().unwrap_or(f64::NEG_INFINITY);
    assert!(results.windows(2).all(|w| test_ba(&w[0]) >= test_ba(&w[1])), "sorted best first");
    assert!(md.contains("## Leak probe"), "{md}");
    let best = &results[0];
    let (name, ba) = (best["name"].as_str().unwrap(), test_ba(best));
    let line = if ba >= 0.9 {
        format!(
            "One scalar alone ({name}) separates lane changes from keeps with balanced accuracy {ba:.3} on the test split."
        )
    } else {
        format!(
            "No single scalar reaches balanced accuracy 0.9 on the test split (the best, {name}, reaches {ba:.3})."
        )
    };
    assert_eq!(md.matches(&line).count(), 1, "{line}\n{md}");
    assert!(md.contains(&format!("| 1 | {name} | {} |", best["code"].as_str().unwrap())), "{md}");
    assert!(tex.contains("\\label{tab:leak_probe}"), "{tex}");
    let top = metrics["leak_probe_top"].as_array().unwrap();
    let index = |r: &serde_json::Value| r["index"].as_u64().unwrap();
    assert_eq!(top.iter().map(index).collect::<Vec<_>>(), results[..5].iter().map(index).collect::<Vec<_>>());
    // The best scalar of the ego (never missing), recomputed.
    let ego = results.iter().find(|r| r["code"].as_str().unwrap().starts_with("E.")).unwrap();
    let k = ego["index"].as_u64().unwrap() + 1;
    let stump = &ego["stump"];
    let pred = match (stump["threshold"].as_f64(), stump["direction"].as_str().unwrap()) {
        (Some(t), "above") => format!("array_element(f.dop, {k}) > {t:?}"),
        (Some(t), _) => format!("array_element(f.dop, {k}) <= {t:?}"),
        (None, d) => (d == "above").to_string(),
    };
    for (side, key) in [("train", "train_balanced_accuracy"), ("test", "test_balanced_accuracy")] {
        let q = format!(
            "SELECT SUM(CASE WHEN f.label <> 0 AND ({pred}) THEN 1 ELSE 0 END), SUM(CASE WHEN f.label <> 0 THEN 1 ELSE 0 END), \
             SUM(CASE WHEN f.label = 0 AND NOT ({pred}) THEN 1 ELSE 0 END), SUM(CASE WHEN f.label = 0 THEN 1 ELSE 0 END) \
             FROM features f JOIN splits s ON f.case_id = s.case_id WHERE s.split = '{side}'"
        );
        let r: Vec<f64> = csv_rows(&ok(&["sql", "--store", s(store), "--format", "csv", &q]))[0]
            .iter()
            .map(|x| x.parse().unwrap())
            .collect();
        let ba = 0.5 * (r[0] / r[1] + r[2] / r[3]);
        assert!((ba - ego[key].as_f64().unwrap()).abs() < 1e-12, "{side}: {ba} vs {ego}");
    }
}

#[test]
fn same_config_and_seed_give_the_same_stores_and_metrics() {
    // One thread, then two: the models fit side by side on the pool, and the results must not depend on it.
    let runs: Vec<(tempfile::TempDir, Vec<u8>, String)> = ["1", "2"]
        .into_iter()
        .map(|threads| {
            let d = tempfile::tempdir().unwrap();
            let exp = write_experiment(d.path());
            ok(&["run", s(&exp), "--threads", threads]);
            let metrics = std::fs::read(d.path().join("report/metrics.json")).unwrap();
            let store = d.path().join("store");
            // The stores' generations (which name their files) too: partitions are committed in recording
            // order, whatever the workers' timing.
            let manifest: serde_json::Value =
                serde_json::from_slice(&std::fs::read(d.path().join("report/manifest.json")).unwrap()).unwrap();
            let generations = manifest["store_generations"].to_string();
            assert!(generations.contains("tracks") && generations.contains("features"), "{generations}");
            let dump = [
                "SELECT * FROM cases ORDER BY case_id",
                "SELECT case_id, array_to_string(dop, ' '), array_to_string(factors, ' '), array_to_string(mask, ' ') FROM features ORDER BY case_id",
                "SELECT * FROM predictions ORDER BY model, selection, case_id",
                "SELECT * FROM splits ORDER BY case_id",
            ]
            .iter()
            .map(|q| ok(&["sql", "--store", s(&store), "--format", "csv", q]))
            .collect::<Vec<_>>()
            .join("\n");
            (d, metrics, format!("{generations}\n{dump}"))
        })
        .collect();
    assert!(runs[0].2.lines().count() > 100, "the dumps hold the stores");
    assert!(runs[0].2 == runs[1].2, "stores differ between two runs with the same seed (1 and 2 threads)");
    assert!(
        runs[0].1 == runs[1].1,
        "metrics.json differs between two runs with the same seed (1 and 2 threads)"
    );
}
