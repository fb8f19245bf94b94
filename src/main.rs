//! The `fourbar` command-line tool: parses the arguments, calls the library, and maps errors to
//! exit codes (2: bad input, 1: failure while running, 130: interrupted).

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = fourbar::cli::Cli::parse();
    match fourbar::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(1))
        }
    }
}
