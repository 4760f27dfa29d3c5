//! The `quadsim` binary: parses the command line and dispatches to [`quadsim::cli`].
//! `anyhow` lives only here.

use clap::Parser;
use quadsim::cli::{
    Cli, CliError, Command, cmd_compare, cmd_completions, cmd_openapi, cmd_run, cmd_schema,
    cmd_validate,
};

fn main() -> anyhow::Result<std::process::ExitCode> {
    let cli = Cli::parse();
    let result: Result<(), CliError> = match &cli.command {
        Command::Run(a) => cmd_run(a),
        Command::Compare(a) => cmd_compare(a),
        Command::Validate(a) => cmd_validate(a),
        Command::Batch(a) => quadsim::batch::cmd_batch(a),
        Command::Openapi(a) => cmd_openapi(a),
        Command::Schema => cmd_schema(),
        Command::Healthcheck(a) => quadsim::cli::cmd_healthcheck(a),
        Command::Completions { shell } => cmd_completions(*shell),
        Command::Serve(a) => Ok(serve_blocking(quadsim::server::serve(a.clone()))?),
        Command::Demo(a) => Ok(serve_blocking(quadsim::demo::demo(a.clone()))?),
        Command::Worker(a) => Ok(serve_blocking(quadsim::server::worker(a.clone()))?),
    };
    if let Err(e) = result {
        #[allow(
            clippy::print_stderr,
            reason = "the CLI reports its one error on stderr"
        )]
        {
            eprintln!("quadsim: {e}");
        }
        // Returned, not `process::exit`: destructors run and buffered output is flushed.
        return Ok(std::process::ExitCode::from(e.exit_code()));
    }
    Ok(std::process::ExitCode::SUCCESS)
}

/// Runs a long-lived command on a multi-threaded runtime. Its threads serve HTTP and talk
/// to the store only; simulations run on the workers' own threads.
fn serve_blocking(
    f: impl std::future::Future<Output = Result<(), quadsim::server::ServeError>>,
) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(f)?;
    Ok(())
}
