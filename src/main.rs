//! The `rtvg` binary: parses the command line and runs one subcommand
//! (`rtvg::cli`, in the library so that tests reach the same parsing and
//! checks in process).

fn main() {
    rtvg::gpu::os::default_sigpipe();
    let cli = <rtvg::cli::Cli as clap::Parser>::parse();
    if let Err(e) = rtvg::cli::run(cli) {
        // Control characters a file put into the message are escaped.
        let msg = format!("{e:#}");
        eprintln!("rtvg: error: {}", rtvg::cli::console::printable(&msg));
        std::process::exit(1);
    }
}
