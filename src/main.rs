//! quadsim CLI entry point.
fn main() {}
