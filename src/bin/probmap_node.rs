//! probmap_node: parse the command line, run the node, map errors to exit codes.
//!
//! Exit codes: 0 after SIGINT or SIGTERM (or `--help`); 2 for a bad command line or parameter,
//! with one line on stderr naming it; 1 when the node cannot run (DDS, runtime).

use std::process::ExitCode;

use probmap::ros::node::{self, NodeError};
use probmap::ros::params::{help_text, Invocation, NodeParams};

fn main() -> ExitCode {
    let params = match NodeParams::from_args(std::env::args().skip(1)) {
        Ok(Invocation::Help) => {
            print!("{}", help_text());
            return ExitCode::SUCCESS;
        }
        Ok(Invocation::Run(params)) => params,
        Err(e) => {
            eprintln!("probmap_node: {e}");
            return ExitCode::from(2);
        }
    };
    match node::run(*params) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ NodeError::Config(_)) => {
            eprintln!("probmap_node: {e}");
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("probmap_node: {e}");
            ExitCode::from(1)
        }
    }
}
