//! One module per verb; each exposes `run(args)`.

pub mod dataset;
pub mod pvdm;

use crate::cli::{Cli, Command};

pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Dataset(cmd) => dataset::run(cmd),
        Command::Pvdm(cmd) => pvdm::run(cmd),
    }
}
