//! `fsg-cli`: the command-line front of fsgslam.

mod picture;

fn main() {}
