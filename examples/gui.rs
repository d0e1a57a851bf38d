//! Opens the annotation workbench: `cargo run --example gui [gui] [DATASET]` (no dataset: the demo).

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .init();
    let dataset = std::env::args_os()
        .skip(1)
        .find(|a| a != "gui")
        .map(std::path::PathBuf::from);
    stemmark::gui::run(dataset)
}
