//! What `livingspace avatar inspect` prints: an [`Avatar`] summarised for
//! people (the `Display` text) and for programs (serde, `--json`).

use std::fmt;

use serde::Serialize;

use super::{Avatar, Format, names};
use crate::body::{EyeSource, Measures, Part};

/// How one part of the body is served.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartLine {
    pub part: Part,
    /// The file's joint (or site) that serves it.
    pub joint: Option<String>,
    /// How it was estimated, when the file has no joint for it.
    pub estimated: Option<String>,
    /// Rest position, avatar frame, metres; `None` when the body lacks it.
    pub rest: Option<[f32; 3]>,
    /// The standard names looked for.
    pub looked_for: Vec<String>,
}

/// The inspection of one avatar file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub file: String,
    pub format: Format,
    pub hanim_version: String,
    pub name: String,
    pub joint_count: usize,
    pub site_count: usize,
    pub loa: Option<u8>,
    pub loa_next_missing: Vec<String>,
    pub parts: Vec<PartLine>,
    pub measures: Measures,
    pub eye_height_m: f32,
    pub eye_source: EyeSource,
    pub can_walk: bool,
    /// The leg parts missing, each with the names looked for.
    pub missing_for_walking: Vec<PartLine>,
    pub warnings: Vec<String>,
}

impl Report {
    #[must_use]
    pub fn new(file: &str, a: &Avatar) -> Report {
        let line = |p: Part| PartLine {
            part: p,
            joint: a.body.served_by.get(&p).cloned(),
            estimated: a.estimated.get(&p).cloned(),
            rest: a.body.rest.get(&p).map(|v| v.to_array()),
            looked_for: names::candidates(p),
        };
        Report {
            file: file.to_string(),
            format: a.format,
            hanim_version: a.humanoid.version.clone(),
            name: a.humanoid.name.clone(),
            joint_count: a.joint_count(),
            site_count: a.humanoid.sites.len(),
            loa: a.loa,
            loa_next_missing: a.loa_missing.clone(),
            parts: Part::ALL.iter().map(|p| line(*p)).collect(),
            measures: a.measures(),
            eye_height_m: a.body.eye_height,
            eye_source: a.body.eye_source,
            can_walk: a.can_walk(),
            missing_for_walking: a.body.missing_for_walking().into_iter().map(line).collect(),
            warnings: a.warnings.clone(),
        }
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}: {} ({})", self.file, self.name, self.format)?;
        writeln!(f, "  H-Anim version: {}", self.hanim_version)?;
        let loa = self
            .loa
            .map_or_else(|| "none (no humanoid_root)".to_string(), |l| l.to_string());
        write!(
            f,
            "  joints: {}, sites: {}, level of articulation: {loa}",
            self.joint_count, self.site_count
        )?;
        if !self.loa_next_missing.is_empty() {
            let n = self.loa_next_missing.len();
            let shown: Vec<&str> = self
                .loa_next_missing
                .iter()
                .take(8)
                .map(String::as_str)
                .collect();
            write!(
                f,
                " (the next level lacks {n}: {}{})",
                shown.join(", "),
                if n > 8 { ", …" } else { "" }
            )?;
        }
        writeln!(f)?;
        writeln!(f, "  parts:")?;
        for p in &self.parts {
            let name = format!("{:?}", p.part);
            match (&p.joint, &p.estimated, p.rest) {
                (Some(j), _, Some(r)) => writeln!(
                    f,
                    "    {name:<10} {j:<32} ({:.3}, {:.3}, {:.3})",
                    r[0], r[1], r[2]
                )?,
                (None, Some(how), Some(r)) => writeln!(
                    f,
                    "    {name:<10} {:<32} ({:.3}, {:.3}, {:.3})",
                    format!("estimated {how}"),
                    r[0],
                    r[1],
                    r[2]
                )?,
                _ => writeln!(
                    f,
                    "    {name:<10} missing (looked for {})",
                    p.looked_for.join(", ")
                )?,
            }
        }
        let m = &self.measures;
        writeln!(
            f,
            "  lengths (m): thigh {:.3}, shin {:.3}, foot {:.3}, upper arm {:.3}, forearm {:.3}, hand {:.3}",
            m.thigh, m.shin, m.foot, m.upper_arm, m.forearm, m.hand
        )?;
        writeln!(
            f,
            "  widths (m): hips {:.3}, shoulders {:.3}; leg length {:.3}; standing height {:.3}",
            m.hip_width, m.shoulder_width, m.leg_length, m.standing_height
        )?;
        let src = match self.eye_source {
            EyeSource::Info => "from the eyeHeight= info string",
            EyeSource::Viewpoint => "from the eye viewpoints",
            EyeSource::Site => "from the eye sites or joints",
            EyeSource::Estimated => {
                "estimated from the head: a skull_tip site, else the skullbase joint"
            }
        };
        writeln!(f, "  eye height: {:.3} m ({src})", self.eye_height_m)?;
        if self.can_walk {
            writeln!(f, "  can walk: yes")?;
        } else {
            let what: Vec<String> = self
                .missing_for_walking
                .iter()
                .map(|p| format!("{:?} (looked for {})", p.part, p.looked_for.join(" or ")))
                .collect();
            writeln!(f, "  can walk: NO, no joint for {}", what.join(", "))?;
        }
        if self.warnings.is_empty() {
            writeln!(f, "  warnings: none")?;
        } else {
            writeln!(f, "  warnings:")?;
            for w in &self.warnings {
                writeln!(f, "    - {w}")?;
            }
        }
        Ok(())
    }
}
