//! `cargo xtask`: build automation. Filled by issue 3.
fn main() {
    eprintln!("xtask: no commands yet");
    std::process::exit(2);
}
