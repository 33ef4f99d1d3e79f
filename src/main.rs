#[cfg(not(target_arch = "wasm32"))]
use std::process::ExitCode;

#[cfg(not(target_arch = "wasm32"))]
use clap::Parser;

/// The browser build (`web/build.sh`): the window on the page's canvas.
#[cfg(target_arch = "wasm32")]
fn main() {
    #[cfg(feature = "web")]
    rafsim::gui::web::start();
}

#[cfg(not(target_arch = "wasm32"))]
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
