//! The arena demo.

use super::CliError;

#[derive(clap::Args, Debug, Default)]
pub struct DemoArgs {}

pub fn run(_a: DemoArgs) -> Result<(), CliError> {
    Err(CliError::Invalid("demo not wired yet".into()))
}
