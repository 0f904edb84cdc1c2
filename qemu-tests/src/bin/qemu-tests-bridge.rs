//! `qemu-tests-bridge IFACE HOST:PORT`: the test VM's `vcan0` on the boards' CAN hub
//! (`qemu_tests::bridge`).

fn main() -> std::process::ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [iface, hub] = args.as_slice() else {
        eprintln!("usage: qemu-tests-bridge IFACE HOST:PORT");
        return std::process::ExitCode::from(2);
    };
    match qemu_tests::bridge::run(iface, hub) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("qemu-tests-bridge {iface} {hub}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
