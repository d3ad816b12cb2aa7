//! Simulates a set from an optional TOML config and prints the realism summary and the throughput.
//!
//! `cargo run -p dlc-sim --example simulate -- OUT_DIR [CONFIG.toml [RECORDING_ID]]` (with an id, only that
//! recording is simulated).

use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args.next().ok_or("usage: simulate OUT_DIR [CONFIG.toml]")?;
    let cfg = match args.next() {
        Some(p) => dlc_sim::SimConfig::from_toml_str(&std::fs::read_to_string(p)?)?,
        None => dlc_sim::SimConfig { recordings: 1, ..Default::default() },
    };
    let t0 = Instant::now();
    if let Some(id) = args.next() {
        let out = std::path::Path::new(&out);
        std::fs::create_dir_all(out)?;
        let r = dlc_sim::simulate_recording(&cfg, id.parse()?, out)?;
        let secs = t0.elapsed().as_secs_f64();
        println!("{}", dlc_sim::SimSummary::from_recordings(vec![r.clone()]));
        println!("{} rows in {secs:.2} s = {:.0} rows/s", r.rows, r.rows as f64 / secs);
        return Ok(());
    }
    let summary =
        dlc_sim::simulate(&cfg, std::path::Path::new(&out), &|id| eprintln!("recording {id:02} done"))?;
    let secs = t0.elapsed().as_secs_f64();
    println!("{summary}");
    println!("{} rows in {secs:.2} s = {:.0} rows/s", summary.total.rows, summary.total.rows as f64 / secs);
    Ok(())
}
