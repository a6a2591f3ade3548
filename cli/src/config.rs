//! `gazecal config`: the service's configuration file.

use anyhow::Context;
use gazecal_service::{ServiceConfig, DEFAULT_TOML};
use std::io::Read;
use std::path::PathBuf;

/// `gazecal config <action>`.
#[derive(Debug, clap::Subcommand)]
pub enum ConfigCommand {
    /// Print the default configuration: a commented TOML file with every field.
    ///
    /// Save it, edit what you need (every field is optional) and pass it to `gazecal serve
    /// --config FILE`.
    Default,
    /// Check a configuration file: parse it and check every value; errors name the file, the
    /// field and (for syntax errors) the line.
    Check {
        /// The file; `-` reads standard input.
        file: PathBuf,
    },
}

/// Runs `gazecal config …`.
/// The service's configuration as the commands that take `--config FILE` and `--prefix P`
/// see it: the file's (default: the built-in one), with the prefix overridden when given.
pub fn service_config(file: Option<&std::path::Path>, prefix: Option<&str>) -> anyhow::Result<ServiceConfig> {
    let mut config = match file {
        Some(path) => ServiceConfig::load(path).context("bad --config")?,
        None => ServiceConfig::default(),
    };
    if let Some(prefix) = prefix {
        config.prefix = prefix.to_owned();
    }
    Ok(config)
}

pub fn run(command: &ConfigCommand) -> anyhow::Result<()> {
    match command {
        ConfigCommand::Default => {
            print!("{DEFAULT_TOML}");
            Ok(())
        }
        ConfigCommand::Check { file } => {
            let config = if file.as_os_str() == "-" {
                let mut text = String::new();
                std::io::stdin()
                    .read_to_string(&mut text)
                    .context("cannot read standard input")?;
                ServiceConfig::parse(&text, "<stdin>")?
            } else {
                ServiceConfig::load(file)?
            };
            println!(
                "{}: ok (prefix {:?}, serving {:?}, wake {:?}, capacity {})",
                if file.as_os_str() == "-" {
                    "<stdin>".to_string()
                } else {
                    file.display().to_string()
                },
                config.prefix,
                config.serving,
                config.wake,
                config.capacity
            );
            Ok(())
        }
    }
}
