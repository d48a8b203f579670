//! (being written)
#[derive(Debug, Clone, clap::Args)]
pub struct DiagnoseArgs {}
pub fn run_cli(_a: DiagnoseArgs) -> anyhow::Result<()> {
    Ok(())
}
