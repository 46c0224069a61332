//! The `dmbd` binary: parse arguments, run, map the outcome to an exit code
//! (0 ok, 1 the plan failed validation, 2 bad input or usage).

fn main() {
    std::process::exit(dmbd::cli::main());
}
