//! `semmap simulate`.

/// Arguments of `semmap simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {}

/// Run `semmap simulate`.
pub fn run(_args: SimulateArgs) -> anyhow::Result<()> {
    anyhow::bail!("semmap simulate is not implemented yet")
}
