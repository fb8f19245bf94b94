//! `fourbar config`: prints the configuration as commented TOML.

use std::path::PathBuf;

use clap::Args;

use fourbar::error::Error;

/// Arguments of `fourbar config`.
#[derive(Debug, Default, Args)]
pub struct ConfigArgs {
    /// Print this file's effective configuration (its values, the defaults elsewhere) instead
    /// of the defaults; the file is validated on the way.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// Runs `fourbar config`.
///
/// # Errors
/// The file's configuration error.
pub fn run(args: &ConfigArgs) -> Result<(), Error> {
    let cfg = super::load_config(args.config.as_deref())?;
    super::out(cfg.to_commented_toml())
}
