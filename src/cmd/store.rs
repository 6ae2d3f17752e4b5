//! `livingspace store check` and `store backup DIR`: redb's own integrity
//! check of a host's store, and a checked copy of it, for a host that is
//! stopped (a running host holds its store, and is refused). It reads and
//! copies the store's file and prints; no runtime, no network.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum StoreCmd {
    /// Checks a host's store with redb's integrity check and says what it
    /// holds (a file redb can repair is repaired, and said so).
    Check {
        /// The host's --data folder; default: the platform's data folder.
        #[arg(long)]
        data: Option<PathBuf>,
    },
    /// Copies a host's store into DIR (a new or empty folder) and checks
    /// the copy; `host --data DIR` then starts from it.
    Backup {
        /// Where the copy goes.
        dir: PathBuf,
        /// The host's --data folder; default: the platform's data folder.
        #[arg(long)]
        data: Option<PathBuf>,
    },
}

fn data_dir(data: Option<&PathBuf>) -> Result<PathBuf> {
    match data {
        Some(d) => Ok(d.clone()),
        None => super::host::platform_data_dir(),
    }
}

fn say(what: &str, c: &actors::StoreChecked) {
    println!(
        "{what} {}: {}, format {}, {} changes in the room's log, {} avatar files, {} slide images",
        c.path.display(),
        if c.intact {
            "intact"
        } else {
            "was damaged and has been repaired by redb"
        },
        c.format,
        c.changes,
        c.avatars,
        c.slides
    );
}

pub fn run(cmd: &StoreCmd) -> Result<()> {
    match cmd {
        StoreCmd::Check { data } => {
            let c = actors::Store::check(&data_dir(data.as_ref())?)?;
            say("checked", &c);
        }
        StoreCmd::Backup { dir, data } => {
            let c = actors::Store::backup(&data_dir(data.as_ref())?, dir)?;
            say("backed up to", &c);
        }
    }
    Ok(())
}
