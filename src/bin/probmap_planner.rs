//! probmap_planner: parse the command line, run the example planner, map errors to exit codes.
//!
//! Exit codes as probmap_node's: 0 after SIGINT or SIGTERM (or `--help`); 2 for a bad command
//! line or parameter, with one line on stderr naming it; 1 when the planner cannot run.

use std::process::ExitCode;

use probmap::ros::params::planner::planner_help_text;
use probmap::ros::params::{Invocation, PlannerParams};
use probmap::ros::planner;

fn main() -> ExitCode {
    let params = match PlannerParams::from_args(std::env::args().skip(1)) {
        Ok(Invocation::Help) => {
            print!("{}", planner_help_text());
            return ExitCode::SUCCESS;
        }
        Ok(Invocation::Run(params)) => params,
        Err(e) => {
            eprintln!("probmap_planner: {e}");
            return ExitCode::from(2);
        }
    };
    match planner::run(*params) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("probmap_planner: {e}");
            ExitCode::from(1)
        }
    }
}
