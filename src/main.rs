//! The `quadsim` binary: parses the command line and dispatches to [`quadsim::cli`].
//! `anyhow` lives only here.

use clap::Parser;
use quadsim::cli::{Cli, CliError, Command, cmd_compare, cmd_run, cmd_validate};

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let result: Result<(), CliError> = match &cli.command {
        Command::Run(a) => cmd_run(a),
        Command::Compare(a) => cmd_compare(a),
        Command::Validate(a) => cmd_validate(a),
    };
    if let Err(e) = result {
        #[allow(
            clippy::print_stderr,
            reason = "the CLI reports its one error on stderr"
        )]
        {
            eprintln!("quadsim: {e}");
        }
        std::process::exit(e.exit_code());
    }
    Ok(())
}
