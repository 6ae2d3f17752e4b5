//! `livingspace avatar inspect`: says what an H-Anim file holds (format,
//! joints, the joint serving each body part, lengths, eye height, warnings),
//! as text or JSON. It reads the one file and prints; it needs no runtime,
//! no logging and no network.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Subcommand;

#[derive(Subcommand)]
pub enum AvatarCmd {
    /// What an H-Anim file holds: format, joints, the joint serving each body
    /// part, lengths, eye height, warnings.
    Inspect {
        /// A VRML97 (.wrl, .wrz, .wrl.gz) or X3D (.x3d) file, or `default`
        /// for the built-in avatar.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: &AvatarCmd) -> Result<()> {
    match cmd {
        AvatarCmd::Inspect { file, json } => {
            let (shown, avatar) = if file.as_os_str() == "default" {
                ("default".to_string(), world::hanim::default_avatar())
            } else {
                let a = world::hanim::load_file(file)
                    .with_context(|| format!("cannot load {} as an avatar", file.display()))?;
                (file.display().to_string(), a)
            };
            let report = world::hanim::Report::new(&shown, &avatar);
            if *json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(())
        }
    }
}
