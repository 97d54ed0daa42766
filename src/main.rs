//! The `scores` binary: argument parsing over the `scores` library.

mod cli;

fn main() {
    std::process::exit(cli::run());
}
