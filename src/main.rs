//! The `ductbench` command.

use clap::Parser;

fn main() {
    ductbench::flight::quiet_duct_failures();
    ductbench::base::stop::install();
    let cli = ductbench::cli::Cli::parse();
    if let Err(e) = ductbench::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
