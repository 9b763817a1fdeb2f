use clap::Parser;

fn main() {
    let cli = lfsn::cli::Cli::parse();
    if let Err(e) = lfsn::cli::run(cli) {
        eprintln!("lfsn: error: {e}");
        std::process::exit(1);
    }
}
