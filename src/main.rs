//! The `fourbar` command-line tool: parses the arguments, calls the library, and maps errors to
//! exit codes (2: bad input, 1: failure while running, 128 + signal: interrupted — 130 for
//! SIGINT, 143 for SIGTERM).

use std::io::Write as _;
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // `print!` panics when stdout cannot be written (`> /dev/full`); the commands write through
    // `fourbar_cli::cli::out`, and this turns any write left elsewhere into the same one-line error.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if let Some(reason) = msg.strip_prefix("failed printing to stdout: ") {
            eprintln!("error: stdout: cannot write: {reason}");
            std::process::exit(1);
        }
        default_hook(info);
    }));
    let cli = match fourbar_cli::cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // --help and --version go to stdout: a failed write there is a failure too.
            let printed = e.print();
            let flushed = std::io::stdout().flush();
            if let Err(w) = printed.and(flushed) {
                eprintln!("error: stdout: cannot write: {w}");
                return ExitCode::from(1);
            }
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    let outcome = fourbar_cli::cli::run(cli).and_then(|()| {
        std::io::stdout().flush().map_err(|e| {
            fourbar::error::Error::Write {
                path: "stdout".to_owned(),
                reason: e.to_string(),
            }
            .into()
        })
    });
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(1))
        }
    }
}
