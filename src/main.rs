fn main() {
    let cli = lfsn::cli::Cli::parse_args();
    let result = lfsn::cli::run(cli);
    let validation = lfsn::cli::validation_messages();
    for m in &validation {
        eprintln!("lfsn: validation: {m}");
    }
    if let Err(e) = result {
        eprintln!("lfsn: error: {e}");
        std::process::exit(1);
    }
    if !validation.is_empty() {
        std::process::exit(3);
    }
}
