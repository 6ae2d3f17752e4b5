//! `livingspace animate`: renders one motion of an avatar (walk, turn, sit,
//! wave, point, …) to a BVH file and prints its measurements (foot slide,
//! steps, target error), as text or JSON. Pure computation through
//! `world::anim::render`; it reads the avatar file named and writes the one
//! BVH file, nothing more.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use glam::Vec3;
use world::anim::render::{self, Motion, Spec};

#[derive(Args)]
pub struct AnimateArgs {
    /// The avatar (H-Anim VRML or X3D, VRM, glTF); without it, the default avatar.
    #[arg(long)]
    avatar: Option<PathBuf>,
    /// walk, turn, sit, stand, wave, nod, look, point or press.
    #[arg(long)]
    motion: Motion,
    /// Walking speed along the facing, m/s (negative walks backwards).
    #[arg(long, default_value_t = 1.4, allow_negative_numbers = true)]
    speed: f32,
    /// Sideways walking speed to the avatar's left, m/s.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    sideways: f32,
    /// Turning rate, degrees per second (positive turns left).
    #[arg(long, default_value_t = 90.0, allow_negative_numbers = true)]
    turn_rate: f32,
    /// Point, press or look at X,Y,Z (world metres; the avatar stands at
    /// the origin facing +Z).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    target: Option<Vec3>,
    /// Length of the clip (default: the motion's own).
    #[arg(long, allow_negative_numbers = true)]
    seconds: Option<f32>,
    /// Sit / stand: the seat's height, metres.
    #[arg(long, default_value_t = 0.45)]
    seat_height: f32,
    /// Sit / stand: a chair without arm rests.
    #[arg(long)]
    no_chair_arms: bool,
    /// Where to write the BVH.
    #[arg(long)]
    out: PathBuf,
    /// Print the measurements as JSON.
    #[arg(long)]
    json: bool,
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|p| p.trim().parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("'{s}' is not X,Y,Z (numbers)"))?;
    match v[..] {
        [x, y, z] => Ok(Vec3::new(x, y, z)),
        _ => Err(format!("'{s}' is not X,Y,Z")),
    }
}

impl AnimateArgs {
    /// The motion to render, its speeds, turning rate, length and seat
    /// height checked to lie within what the renderer does.
    pub fn spec(&self) -> Result<Spec> {
        for (what, v) in [("--speed", self.speed), ("--sideways", self.sideways)] {
            if !v.is_finite() || v.abs() > 3.0 {
                bail!("{what} must be within ±3 m/s, not {v}");
            }
        }
        if !self.turn_rate.is_finite() || self.turn_rate.abs() > 720.0 {
            bail!("--turn-rate must be within ±720°/s, not {}", self.turn_rate);
        }
        if let Some(s) = self.seconds
            && !(s.is_finite() && s > 0.0 && s <= 600.0)
        {
            bail!("--seconds must be more than 0 and at most 600, not {s}");
        }
        if !(0.2..=1.0).contains(&self.seat_height) {
            bail!(
                "--seat-height must be 0.2 to 1.0 m, not {}",
                self.seat_height
            );
        }
        Ok(Spec {
            motion: self.motion,
            speed: self.speed,
            sideways: self.sideways,
            turn_rate_deg: self.turn_rate,
            target: self.target,
            seconds: self.seconds,
            seat_height: self.seat_height,
            chair_arms: !self.no_chair_arms,
        })
    }
}

pub fn run(a: AnimateArgs) -> Result<()> {
    let body = match &a.avatar {
        Some(path) => {
            let avatar = world::hanim::load_file(path)
                .with_context(|| format!("cannot load the avatar {}", path.display()))?;
            for w in &avatar.warnings {
                eprintln!("warning: {w}");
            }
            avatar.body
        }
        None => world::hanim::default_avatar().body,
    };
    let spec = a.spec()?;
    let r = render::render(body, &spec).context("cannot do that motion")?;
    let bvh = r.clip().to_bvh();
    std::fs::write(&a.out, bvh).with_context(|| format!("cannot write {}", a.out.display()))?;
    let m = &r.measurements;
    if a.json {
        println!("{}", serde_json::to_string_pretty(m)?);
    } else {
        println!(
            "wrote {} ({} frames at {} fps)",
            a.out.display(),
            r.poses.len(),
            render::FPS
        );
        println!(
            "foot slide {:.3} mm max, below floor {:.3} mm max, {} steps",
            m.foot_slide_mm_max, m.foot_below_floor_mm_max, m.steps
        );
        if let (Some(s), Some(c)) = (m.step_length_m, m.cadence_steps_per_min) {
            println!("step {s:.3} m, cadence {c:.1} steps/min");
        }
        if let Some(e) = m.target_error_m {
            println!("target error {:.4} m", e);
        }
        if let Some(e) = m.pelvis_seat_error_m {
            println!("pelvis off the seat by {:.4} m", e);
        }
        for n in &m.notes {
            println!("note: {n}");
        }
    }
    Ok(())
}
