//! Shared helpers of the parameter tests: run a command line, take its error, write a file.

use std::path::{Path, PathBuf};

use super::{Invocation, NodeParams, ParamError};

/// The parameters of command line `args` (without the program name); panics on `--help`.
pub(super) fn run(args: &[&str]) -> Result<NodeParams, ParamError> {
    match NodeParams::from_args(args)? {
        Invocation::Run(p) => Ok(*p),
        Invocation::Help => panic!("asked for help"),
    }
}

/// The error `args` are refused with, checked to be one line.
pub(super) fn err(args: &[&str]) -> String {
    let e = run(args).expect_err("should be refused");
    let text = e.to_string();
    assert!(!text.contains('\n'), "error is one line: {text}");
    text
}

/// Writes `text` to a file `name` in this process's temporary directory.
pub(super) fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("probmap_params_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// The path of `config/<name>` in the crate.
pub(super) fn config_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}
