//! Shared helpers of the parameter tests: run a command line, take its error, write a file.

use std::path::{Path, PathBuf};

use super::{Declaration, Invocation, NodeParams, ParamError, Range, Spec};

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

/// A double list parameter as the declarations could hold one (none is declared yet).
pub(super) const HORIZONS: Declaration = Declaration {
    name: "test.horizons",
    spec: Spec::DoubleArray {
        default: &[],
        range: Range::left_open(0.0, 30.0),
        max_len: 3,
    },
    unit: "s",
    description: "Seconds ahead",
    beyond_interface: false,
};

/// A text list parameter of any non-empty texts, any number of them.
pub(super) const NAMES: Declaration = Declaration {
    name: "test.names",
    spec: Spec::TextArray {
        default: &["a", "b"],
        allowed: &[],
        max_len: usize::MAX,
    },
    unit: "",
    description: "Names",
    beyond_interface: false,
};

/// A text list parameter whose elements are one of a few values.
pub(super) const SOURCES: Declaration = Declaration {
    name: "test.sources",
    spec: Spec::TextArray {
        default: &["pose"],
        allowed: &["pose", "tf"],
        max_len: 2,
    },
    unit: "",
    description: "Sources",
    beyond_interface: true,
};
