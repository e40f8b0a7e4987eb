//! The `lamplight` command: the demo (no arguments) and headless rendering.

mod cli;

use clap::Parser;

/// Counts allocations only while `lamplight fuzz` measures a case.
#[global_allocator]
static ALLOC: lamplight::fuzz::PeakAlloc = lamplight::fuzz::PeakAlloc;

fn main() {
    lamplight::fuzz::PeakAlloc::installed();
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // Mesa's software driver warns without it; a private temp dir is harmless.
        // SAFETY: single-threaded at this point, before any other thread starts.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir()) };
    }
    restore_sigpipe();
    let args = cli::Cli::parse();
    if let Err(e) = cli::run(args) {
        let mut shown = e.to_string();
        eprintln!("error: {shown}");
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            let msg = s.to_string();
            // Some errors already quote their cause; do not print it twice.
            if !shown.contains(&msg) {
                eprintln!("  caused by: {msg}");
            }
            shown = msg;
            source = s.source();
        }
        std::process::exit(1);
    }
}

/// A closed pipe (`lamplight compare a.png b.png | head -1`) ends the command quietly,
/// as it does other Unix tools, instead of panicking in `println!`.
fn restore_sigpipe() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: called before any other thread starts; SIG_DFL is always a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
