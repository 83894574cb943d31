//! The `gaitlab` binary: a thin shell over the library (see `gaitlab --help`).

fn main() {
    std::process::exit(gaitlab::cli::main());
}
