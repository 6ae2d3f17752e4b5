//! `livingspace reckon`: measures dead reckoning on a trajectory (a BVH
//! clip's root or a synthetic path) over a simulated link: for each
//! prediction model, the updates a pilot sends and the drones' error, and
//! what each update was sent for, as tables or JSON. Pure computation through `world::reckon::sim`; it reads
//! the trajectory file and prints, nothing more.

use std::path::Path;

use anyhow::{Context, Result, bail};
use clap::Args;
use world::reckon::Model;
use world::reckon::sim::{Metrics, Network, Trajectory, simulate};
use world::{Driver, Viewpoint};

use super::ReckoningArgs;

#[derive(Args)]
pub struct ReckonArgs {
    /// A BVH file (its root's path and facing), or synthetic:circle:R:SPEED,
    /// synthetic:line:SPEED, synthetic:stopstart, synthetic:walk:SPEED.
    #[arg(long)]
    trajectory: String,
    /// all, or one of hold, fpw, rpw, rvw, circle, ours.
    #[arg(long, default_value = "all")]
    model: String,
    #[command(flatten)]
    reckoning: ReckoningArgs,
    /// One-way latency of the simulated link, ms.
    #[arg(long, default_value_t = 0.0)]
    latency_ms: f64,
    /// Jitter (± uniform) of the simulated link, ms.
    #[arg(long, default_value_t = 0.0)]
    jitter_ms: f64,
    /// Probability that an update is lost, 0 to 1.
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Seed of the simulated link's randomness (runs repeat exactly).
    #[arg(long, default_value_t = 0x5eed)]
    seed: u64,
    /// Loop a BVH clip for this long, as `join --drive bvh:FILE` does
    /// (each pass starting where the last ended).
    #[arg(long)]
    seconds: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

impl ReckonArgs {
    /// The simulated link, its loss a probability and its delays not
    /// negative.
    pub fn link(&self) -> Result<Network> {
        if !(0.0..=1.0).contains(&self.loss) || self.latency_ms < 0.0 || self.jitter_ms < 0.0 {
            bail!("--loss must lie in 0..1 and --latency-ms, --jitter-ms must not be negative");
        }
        Ok(Network {
            latency_s: self.latency_ms / 1000.0,
            jitter_s: self.jitter_ms / 1000.0,
            loss: self.loss,
            seed: self.seed,
        })
    }

    /// The trajectory: synthetic, a BVH clip looped for `--seconds`, or
    /// the clip once at 60 Hz.
    pub fn trajectory(&self) -> Result<Trajectory> {
        Ok(match self.trajectory.strip_prefix("synthetic:") {
            Some(spec) => Trajectory::synthetic(spec).map_err(anyhow::Error::msg)?,
            None => match self.seconds {
                Some(secs) => looped(&self.trajectory, secs)?,
                None => {
                    let clip = world::bvh::Clip::load(
                        Path::new(&self.trajectory),
                        world::bvh::Units::Auto,
                    )
                    .with_context(|| format!("cannot read the trajectory {}", self.trajectory))?;
                    Trajectory::from_clip(&clip, 60.0)
                }
            },
        })
    }

    /// Every model, or the one named.
    pub fn models(&self) -> Result<Vec<Model>> {
        Ok(if self.model == "all" {
            Model::ALL.to_vec()
        } else {
            vec![self.model.parse().map_err(anyhow::Error::msg)?]
        })
    }
}

pub fn run(a: &ReckonArgs) -> Result<()> {
    let policy = a.reckoning.policy()?;
    let link = a.link()?;
    let traj = a.trajectory()?;
    let models = a.models()?;
    let results: Vec<_> = models
        .into_iter()
        .map(|m| simulate(&traj, m, policy, link, &actors::wire_len))
        .collect();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    print_table(&results);
    println!();
    print_reasons(&results);
    Ok(())
}

/// One row per model: what each update was sent for (threshold updates by
/// the threshold that sent them), and how many changed the drones' stride.
fn print_reasons(results: &[Metrics]) {
    println!(
        "{:7} {:>6} {:>6} {:>6} {:>9} {:>8} {:>6} {:>10} {:>7} {:>7} {:>5}",
        "sent",
        "first",
        "start",
        "stop",
        "position",
        "heading",
        "both",
        "heartbeat",
        "input",
        "repair",
        "gait"
    );
    for m in results {
        let r = |k: &str| m.updates_by_reason.get(k).copied().unwrap_or(0);
        let c = |k: &str| m.threshold_by_cause.get(k).copied().unwrap_or(0);
        println!(
            "{:7} {:6} {:6} {:6} {:9} {:8} {:6} {:10} {:7} {:7} {:5}",
            m.model,
            r("first"),
            r("start"),
            r("stop"),
            c("position"),
            c("heading"),
            c("both"),
            r("heartbeat"),
            r("input"),
            r("repair"),
            m.gait_changes
        );
    }
}

/// One row per model: updates, bytes, and the drones' errors.
fn print_table(results: &[Metrics]) {
    println!(
        "{:7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "model",
        "upd/s",
        "bytes/s",
        "pos95 m",
        "posmax m",
        "head95 °",
        "headmax °",
        "loco95 m",
        "lhead95 °",
        "jump m"
    );
    for m in results {
        println!(
            "{:7} {:9.2} {:9.0} {:9.3} {:9.3} {:9.2} {:9.2} {:9.3} {:9.2} {:9.4}",
            m.model,
            m.updates_per_s,
            m.bytes_per_s,
            m.pos_err_p95_m,
            m.pos_err_max_m,
            m.heading_err_p95_deg,
            m.heading_err_max_deg,
            m.loco_err_p95_m,
            m.loco_heading_err_p95_deg,
            m.max_jump_per_frame_m
        );
    }
}

/// A BVH clip looped for `secs` at 60 Hz, exactly as `join --drive bvh:`
/// walks it.
fn looped(path: &str, secs: f64) -> Result<Trajectory> {
    let driver = Driver::bvh(Path::new(path))?;
    let start = Viewpoint::new(glam::Vec3::ZERO, 0.0);
    let n = (secs * 60.0).max(1.0) as u64;
    let samples = (0..=n)
        .map(|k| {
            let t = k as f64 / 60.0;
            let vp = driver.viewpoint_at(start, t as f32);
            world::reckon::estimate::Sample {
                t_s: t,
                pos: vp.pos_world,
                heading: vp.heading,
            }
        })
        .collect();
    // The clip's ankles too, as the driver gives them to `join`'s pilot.
    let feet = (0..=n)
        .map(|k| driver.feet_at(start, k as f32 / 60.0))
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default();
    Ok(Trajectory { samples, feet })
}
