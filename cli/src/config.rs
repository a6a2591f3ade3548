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
