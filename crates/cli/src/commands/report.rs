//! `elast report`: Table 1 and the HTML page from every evaluated cell.

use std::path::PathBuf;

use anyhow::Result;

use elast_runner::Results;
use elast_runner::layout::DEFAULT_RESULTS;
use elast_runner::report::write_report;

#[derive(clap::Args)]
pub struct Args {
    #[arg(long, default_value = DEFAULT_RESULTS)]
    out: PathBuf,
}

pub fn run(a: &Args) -> Result<()> {
    let written = write_report(&Results::new(&a.out))?;
    for s in &written.skipped {
        eprintln!("skipped {}: {}", s.path.display(), s.reason);
    }
    let dir = written.dir;
    print!("{}", std::fs::read_to_string(dir.join("TABLE1.md"))?);
    println!(
        "\nreport: {}/TABLE1.md, table1.csv and index.html",
        dir.display()
    );
    Ok(())
}
