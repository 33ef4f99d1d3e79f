use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = rafsim::cli::Cli::parse();
    match rafsim::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}
