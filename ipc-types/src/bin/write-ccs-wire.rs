//! Writes `drivers/python/ccs_wire.py`, the contract for Python, from this crate.
//!
//!     cargo run -p ipc-types --bin write-ccs-wire [PATH]

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let path = std::env::args_os().nth(1).map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../drivers/python/ccs_wire.py"))
    });
    match std::fs::write(&path, ipc_types::mirror::python()) {
        Ok(()) => {
            println!("wrote {}", path.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("write-ccs-wire: {}: {e}", path.display());
            ExitCode::FAILURE
        }
    }
}
