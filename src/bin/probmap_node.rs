//! probmap_node: parse the command line, run the node, map errors to exit codes.
fn main() {}
