//! `livingspace avatar inspect`: says what an avatar file (H-Anim, VRM,
//! glTF) holds (format, joints, the joint serving each body part, lengths,
//! eye height, warnings), as text or JSON; `livingspace avatar convert`: writes it as a skinned
//! glTF binary (.glb), the file the host serves the page. They read the one
//! file (and its textures) and print or write one file; no runtime, no
//! logging, no network.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Subcommand;

#[derive(Subcommand)]
pub enum AvatarCmd {
    /// What an avatar file (H-Anim, VRM or glTF) holds: format, joints, the
    /// joint serving each body part, lengths, eye height, warnings.
    Inspect {
        /// A VRML97 (.wrl, .wrz, .wrl.gz), X3D (.x3d), VRM (.vrm) or glTF
        /// (.glb, .gltf) file, or `default` for the built-in avatar.
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Writes an avatar file as a skinned glTF 2.0 binary (.glb): its
    /// geometry (or a generated body), one joint per body part.
    Convert {
        /// A VRML97 (.wrl, .wrz, .wrl.gz), X3D (.x3d), VRM (.vrm) or glTF
        /// (.glb, .gltf) file, or `default` for the built-in avatar.
        file: PathBuf,
        /// Where to write the .glb.
        #[arg(long)]
        out: PathBuf,
    },
}

fn load(file: &std::path::Path) -> Result<(String, world::hanim::Avatar)> {
    if file.as_os_str() == "default" {
        Ok(("default".to_string(), world::hanim::default_avatar()))
    } else {
        let a = world::hanim::load_file(file)
            .with_context(|| format!("cannot load {} as an avatar", file.display()))?;
        Ok((file.display().to_string(), a))
    }
}

pub fn run(cmd: &AvatarCmd) -> Result<()> {
    match cmd {
        AvatarCmd::Inspect { file, json } => {
            let (shown, avatar) = load(file)?;
            let report = world::hanim::Report::new(&shown, &avatar);
            if *json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                print!("{report}");
            }
            Ok(())
        }
        AvatarCmd::Convert { file, out } => {
            let (shown, avatar) = load(file)?;
            let glb = world::hanim::glb::write(&avatar)
                .with_context(|| format!("cannot write {shown} as glTF"))?;
            std::fs::write(out, &glb.bytes)
                .with_context(|| format!("cannot write {}", out.display()))?;
            for w in avatar.warnings.iter().chain(&glb.warnings) {
                eprintln!("warning: {w}");
            }
            println!(
                "wrote {}: {} bytes, {} joints, {} vertices, {} triangles, {:.3} m tall ({}; \
                 standing height {:.3} m)",
                out.display(),
                glb.bytes.len(),
                glb.joints,
                glb.vertices,
                glb.triangles,
                glb.height,
                if glb.generated {
                    "a generated body: the file has no usable geometry"
                } else {
                    "the file's own geometry"
                },
                avatar.measures().standing_height
            );
            Ok(())
        }
    }
}
