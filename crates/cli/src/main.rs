//! The `dreb` command line.
fn main() {}
