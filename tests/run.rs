//! `dlc run` end to end: one experiment file drives simulate → ingest → label → features → train → report;
//! reruns skip what is unchanged and a changed section redoes only the stages after it; config errors name
//! the key.

use crate::util::{fails, ok, s};

/// A tiny experiment: one 2-minute simulated recording, two quick models, no figures.
pub fn experiment(dir: &std::path::Path, protocol: &str) -> String {
    format!(
        "name = \"tiny\"\nseed = 5\n[data]\nsource = \"simulate\"\ndir = \"{}\"\n[simulate]\nrecordings = 1\nduration_s = 120\nwarmup_s = 60\n\
         [ingest]\nstore = \"{}\"\n[labelling]\nprotocol = \"{protocol}\"\n\
         [train]\nmodels = [\"dsa_dlc_no_ds\", \"gap_acceptance\"]\nsplit = \"random\"\n[train.dsa]\nepochs = 1\n\
         [report]\ndir = \"{}\"\nbootstrap_resamples = 20\nfigures = false\nreference = \"dsa_dlc_no_ds\"\n",
        s(&dir.join("sim")),
        s(&dir.join("store")),
        s(&dir.join("report"))
    )
}

/// Runs `dlc args…` without `--quiet` (stderr is no terminal, so no bars are drawn), asserting success.
fn loud(args: &[&str]) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dlc")).args(args).output().expect("run dlc");
    assert!(out.status.success(), "dlc {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("utf8")
}

/// Asserts that `out` ends with the stage table: a header, then one line per stage of `stages` in order,
/// each with its wall time, a throughput (`–` for the report and the total) and its peak memory.
fn stage_lines(out: &str, stages: &[&str]) {
    let lines: Vec<&str> = out.lines().collect();
    let table = &lines[lines.len() - stages.len() - 1..];
    assert!(table[0].starts_with("stage ") && table[0].ends_with("peak memory"), "{out}");
    for (line, stage) in table[1..].iter().zip(stages) {
        let rest = line.strip_prefix(stage).unwrap_or_else(|| panic!("{stage}: {line}"));
        assert!(rest.starts_with(' ') && rest.contains(" s "), "{line}");
        let counted = !matches!(*stage, "report (metrics)" | "total");
        assert_eq!(rest.contains("/s "), counted, "{line}");
        let peak = rest.rsplit("peak ").next().unwrap_or_default();
        let on_linux = peak.ends_with(" MB") || peak.ends_with(" GB");
        assert!(if cfg!(target_os = "linux") { on_linux } else { peak == "n/a" }, "{line}");
    }
}

#[test]
fn reruns_skip_unchanged_stages() {
    let d = tempfile::tempdir().unwrap();
    let exp = d.path().join("tiny.toml");
    std::fs::write(&exp, experiment(d.path(), "paper")).unwrap();
    let first = loud(&["run", s(&exp)]);
    assert!(first.contains("simulated 1 recordings") && first.contains("1 ingested"), "{first}");
    stage_lines(&first, &["simulate", "ingest", "label", "features", "train", "report (metrics)", "total"]);
    // The manifest records the same figures beside each stage's wall time.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.path().join("report/manifest.json")).unwrap()).unwrap();
    let timings = manifest["timings_s"].as_array().unwrap();
    let of = |stage: &str| timings.iter().find(|t| t["stage"] == stage).unwrap();
    assert_eq!(of("ingest")["work"]["unit"], "rows");
    assert_eq!(of("features")["work"]["unit"], "cases");
    assert!(of("train")["per_second"].as_f64().unwrap() > 0.0, "{}", of("train"));
    if cfg!(target_os = "linux") {
        let peak = |t: &serde_json::Value| t["peak_rss_bytes"].as_u64().unwrap();
        let highest = timings.iter().filter(|t| t["stage"] != "total").map(peak).max().unwrap();
        assert_eq!(peak(of("total")), highest, "{timings:?}");
    }
    // Every case has its features: same count, 448 DOP values each.
    let store = d.path().join("store");
    let q = "SELECT (SELECT COUNT(*) FROM cases) AS cases, COUNT(*) AS features, MIN(array_length(dop)) AS dop_min, \
             MAX(array_length(dop)) AS dop_max FROM features";
    let r = &crate::util::csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", q]))[0];
    assert_eq!(r[0], r[1], "{r:?}");
    assert_eq!((r[2].as_str(), r[3].as_str()), ("448", "448"));
    // Train three quick models on those features; predictions are probabilities for every test case.
    let tcfg = d.path().join("train.toml");
    std::fs::write(&tcfg, "[train]\nmodels = [\"dsa_dlc_no_ds\", \"gap_acceptance\", \"mobil\"]\nsplit = \"random\"\n[train.dsa]\nepochs = 1\n").unwrap();
    let out = loud(&["train", "--store", s(&store), "--config", s(&tcfg)]);
    assert!(out.contains("dsa_dlc_no_ds") && out.contains("best validation macro-F1"), "{out}");
    let last = out.lines().last().unwrap_or_default();
    assert!(last.starts_with("train ") && last.contains(" cases/s ") && last.contains("peak "), "{out}");
    let q = "SELECT model, COUNT(*) AS n, MAX(ABS(p_keep + p_left + p_right - 1.0)) AS err FROM predictions GROUP BY model ORDER BY model";
    let rows = crate::util::csv_rows(&ok(&["sql", "--store", s(&store), "--format", "csv", q]));
    assert_eq!(rows.len(), 3, "{rows:?}");
    assert!(rows.iter().all(|r| r[1] == rows[0][1] && r[2].parse::<f64>().unwrap() < 1e-4), "{rows:?}");
    let second = ok(&["run", s(&exp)]);
    assert!(
        second.contains("simulate: unchanged")
            && second.contains("0 ingested")
            && second.contains("(0 recomputed)")
            && !second.contains("train: unchanged"),
        "`dlc train` by hand replaced the run's models, so the run retrains: {second}"
    );
    let again = ok(&["run", s(&exp)]);
    assert!(again.contains("train: unchanged"), "{again}");
    assert!(!again.contains("peak memory"), "--quiet leaves the stage lines out: {again}");
    // A changed [train] section retrains without relabelling.
    std::fs::write(&exp, experiment(d.path(), "paper").replace("epochs = 1", "epochs = 2")).unwrap();
    let retrain = ok(&["run", s(&exp)]);
    assert!(retrain.contains("(0 recomputed)") && !retrain.contains("train: unchanged"), "{retrain}");
    // A changed labelling section relabels without re-simulating or re-ingesting.
    std::fs::write(&exp, experiment(d.path(), "authors")).unwrap();
    let third = ok(&["run", s(&exp)]);
    assert!(
        third.contains("simulate: unchanged")
            && third.contains("0 ingested")
            && third.contains("(1 recomputed)"),
        "{third}"
    );
    assert!(ok(&["run", s(&exp), "--dry-run"]).contains("experiment tiny"));
}

#[test]
fn config_errors_name_the_key() {
    let d = tempfile::tempdir().unwrap();
    let exp = d.path().join("bad.toml");
    std::fs::write(&exp, experiment(d.path(), "paper").replace("[ingest]\n", "[ingest]\nlenent = true\n"))
        .unwrap();
    let err = String::from_utf8_lossy(&fails(&["run", s(&exp)]).stderr).to_string();
    assert!(err.contains("lenent"), "{err}");
    std::fs::write(&exp, experiment(d.path(), "fast")).unwrap();
    let err = String::from_utf8_lossy(&fails(&["run", s(&exp)]).stderr).to_string();
    assert!(err.contains("protocol") || err.contains("fast"), "{err}");
    std::fs::write(
        &exp,
        experiment(d.path(), "paper").replace("[labelling]\n", "[labelling]\nt_react = -2\n"),
    )
    .unwrap();
    let err = String::from_utf8_lossy(&fails(&["run", s(&exp)]).stderr).to_string();
    assert!(err.contains("labelling.t_react"), "{err}");
    let base = experiment(d.path(), "paper");
    for (from, to, key) in [
        ("[train.dsa]\n", "[train.dsa]\nepoch = 3\n", "epoch"),
        ("split = \"random\"\n", "split = \"random\"\ntest_fraction = 1.5\n", "train.test_fraction"),
        ("\"gap_acceptance\"]", "\"gap_acceptence\"]", "gap_acceptence"),
        ("reference = \"dsa_dlc_no_ds\"", "reference = \"mobil\"", "report.reference"),
        ("figures = false", "figures = 2", "figures"),
        ("figures = false", "figures = false\nreference_arm = \"b32\"", "report.reference_arm"),
    ] {
        std::fs::write(&exp, base.replace(from, to)).unwrap();
        let err = String::from_utf8_lossy(&fails(&["run", s(&exp)]).stderr).to_string();
        assert!(err.contains(key), "error should name {key}: {err}");
    }
    assert!(!d.path().join("sim").exists(), "nothing runs before the whole config validates");
}

#[test]
fn every_shipped_experiment_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let out = ok(&["run", s(&p), "--dry-run"]);
            // simulate, ingest, one line per arm (or one for the experiment itself), report
            let last =
                out.lines().rfind(|l| l.trim_start().chars().next().is_some_and(|c| c.is_ascii_digit()));
            assert!(last.is_some_and(|l| l.contains(". report →")), "{}: {out}", p.display());
            assert!(out.contains("3. ") && out.contains("label ("), "{}: {out}", p.display());
            n += 1;
        }
    }
    assert!(n >= 5, "quickstart, paper, authors, honest, simulated-full: found {n}");
}
