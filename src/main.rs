//! The `quadsim` binary: parses the command line and dispatches to [`quadsim::cli`].
//! `anyhow` lives only here.

use clap::Parser;
use quadsim::cli::{Cli, CliError, Command, cmd_compare, cmd_openapi, cmd_run, cmd_validate};

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let result: Result<(), CliError> = match &cli.command {
        Command::Run(a) => cmd_run(a),
        Command::Compare(a) => cmd_compare(a),
        Command::Validate(a) => cmd_validate(a),
        Command::Openapi => cmd_openapi(),
        Command::Serve(a) => {
            // Runtime threads serve HTTP only; simulations run on the blocking pool.
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()?;
            runtime.block_on(quadsim::server::serve(a.clone()))?;
            return Ok(());
        }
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
