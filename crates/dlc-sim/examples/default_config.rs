//! Prints the default simulator configuration as TOML (every key with its default).

fn main() -> Result<(), Box<dyn std::error::Error>> {
    print!("{}", toml::to_string(&dlc_sim::SimConfig::default())?);
    Ok(())
}
