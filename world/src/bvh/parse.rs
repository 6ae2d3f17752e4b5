//! The BVH text reader: HIERARCHY then MOTION, bounded and checked.

use glam::Vec3;

use super::{BvhError, Channel, Clip, Joint, Units};

/// Largest file accepted: real clips are a few MiB.
pub const MAX_BYTES: usize = 64 << 20;
/// Most joints (End Sites not counted) in one skeleton.
pub const MAX_JOINTS: usize = 1024;
/// Most motion values (frames × channels) in one clip.
pub const MAX_VALUES: usize = 16 << 20;

/// A whitespace tokenizer that knows the line of every token, for errors.
/// `\r` counts as whitespace, so CRLF and mixed line ends read alike.
struct Tokens<'a> {
    text: &'a str,
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn new(text: &'a str) -> Self {
        Self {
            text,
            pos: 0,
            line: 1,
        }
    }

    fn next(&mut self) -> Option<(&'a str, usize)> {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() && bytes[self.pos].is_ascii_whitespace() {
            if bytes[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        if self.pos >= bytes.len() {
            return None;
        }
        let start = self.pos;
        while self.pos < bytes.len() && !bytes[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        Some((&self.text[start..self.pos], self.line))
    }

    fn expect_any(&mut self, what: &str) -> Result<(&'a str, usize), BvhError> {
        self.next().ok_or_else(|| BvhError::Truncated {
            line: self.line,
            expected: what.to_string(),
        })
    }

    fn expect(&mut self, word: &str) -> Result<usize, BvhError> {
        let (tok, line) = self.expect_any(&format!("`{word}`"))?;
        if tok.eq_ignore_ascii_case(word) {
            Ok(line)
        } else {
            Err(BvhError::Syntax {
                line,
                msg: format!("expected `{word}`, found `{}`", clip_token(tok)),
            })
        }
    }

    fn number(&mut self, what: &str) -> Result<f32, BvhError> {
        let (tok, line) = self.expect_any(what)?;
        parse_f32(tok, line, what)
    }

    /// The rest of the current line (for joint names with spaces).
    fn rest_of_line(&mut self) -> (&'a str, usize) {
        let line = self.line;
        let rest = &self.text[self.pos..];
        let end = rest.find('\n').unwrap_or(rest.len());
        self.pos += end;
        (rest[..end].trim(), line)
    }
}

fn clip_token(tok: &str) -> String {
    tok.chars().take(40).collect()
}

fn parse_f32(tok: &str, line: usize, what: &str) -> Result<f32, BvhError> {
    let v: f32 = tok.parse().map_err(|_| BvhError::Syntax {
        line,
        msg: format!("expected a number ({what}), found `{}`", clip_token(tok)),
    })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(BvhError::Syntax {
            line,
            msg: format!("{what} is not finite: `{}`", clip_token(tok)),
        })
    }
}

fn parse_channel(tok: &str, line: usize) -> Result<Channel, BvhError> {
    Ok(match tok.to_ascii_lowercase().as_str() {
        "xposition" => Channel::Xposition,
        "yposition" => Channel::Yposition,
        "zposition" => Channel::Zposition,
        "xrotation" => Channel::Xrotation,
        "yrotation" => Channel::Yrotation,
        "zrotation" => Channel::Zrotation,
        _ => {
            return Err(BvhError::Syntax {
                line,
                msg: format!("unknown channel `{}`", clip_token(tok)),
            });
        }
    })
}

/// Reads one BVH file. See [`Clip`] for what the values mean.
pub fn parse(bytes: &[u8], units: Units) -> Result<Clip, BvhError> {
    if bytes.len() > MAX_BYTES {
        return Err(BvhError::TooLarge {
            bytes: bytes.len(),
            max: MAX_BYTES,
        });
    }
    let text = std::str::from_utf8(bytes).map_err(|e| BvhError::NotText {
        offset: e.valid_up_to(),
    })?;
    let mut t = Tokens::new(text.strip_prefix('\u{feff}').unwrap_or(text));
    match t.next() {
        Some((tok, _)) if tok.eq_ignore_ascii_case("HIERARCHY") => {}
        Some((tok, line)) => {
            return Err(BvhError::NotBvh {
                line,
                found: clip_token(tok),
            });
        }
        None => return Err(BvhError::Empty),
    }
    let mut joints: Vec<Joint> = Vec::new();
    t.expect("ROOT")?;
    parse_joint(&mut t, &mut joints, None, 0)?;
    t.expect("MOTION")?;
    t.expect("Frames:")?;
    let (tok, line) = t.expect_any("the frame count")?;
    let frames: usize = tok.parse().map_err(|_| BvhError::Syntax {
        line,
        msg: format!("bad frame count `{}`", clip_token(tok)),
    })?;
    t.expect("Frame")?;
    t.expect("Time:")?;
    let frame_time = t.number("the frame time")?;
    if frame_time <= 0.0 {
        return Err(BvhError::Syntax {
            line: t.line,
            msg: format!("frame time must be positive, is {frame_time}"),
        });
    }
    let channels: usize = joints.iter().map(|j| j.channels.len()).sum();
    let values = frames.checked_mul(channels).filter(|&n| n <= MAX_VALUES);
    let Some(n_values) = values else {
        return Err(BvhError::TooManyValues {
            frames,
            channels,
            max: MAX_VALUES,
        });
    };
    let mut data = Vec::with_capacity(n_values);
    for i in 0..n_values {
        let (tok, line) = t.next().ok_or(BvhError::MissingValues {
            expected: n_values,
            found: i,
        })?;
        match tok.parse::<f32>() {
            Ok(v) if v.is_finite() => data.push(v),
            _ => {
                let what = format!("value {} of frame {}", i % channels + 1, i / channels);
                return Err(parse_f32(tok, line, &what)
                    .err()
                    .unwrap_or(BvhError::Syntax {
                        line,
                        msg: format!("bad {what}"),
                    }));
            }
        }
    }
    if let Some((_, line)) = t.next() {
        return Err(BvhError::ExtraValues { frames, line });
    }
    Ok(Clip::new(joints, frame_time, frames, data, units))
}

fn parse_joint(
    t: &mut Tokens<'_>,
    joints: &mut Vec<Joint>,
    parent: Option<usize>,
    depth: usize,
) -> Result<(), BvhError> {
    if joints.len() >= MAX_JOINTS || depth > 256 {
        return Err(BvhError::TooManyJoints { max: MAX_JOINTS });
    }
    let (name, line) = t.rest_of_line();
    if name.is_empty() || name == "{" {
        return Err(BvhError::Syntax {
            line,
            msg: "a joint needs a name".into(),
        });
    }
    t.expect("{")?;
    t.expect("OFFSET")?;
    let offset = Vec3::new(
        t.number("OFFSET x")?,
        t.number("OFFSET y")?,
        t.number("OFFSET z")?,
    );
    let line = t.expect("CHANNELS")?;
    let n = t.number("the channel count")?;
    if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
        return Err(BvhError::Syntax {
            line,
            msg: format!("a joint has 0 to 6 channels, not {n}"),
        });
    }
    let mut channels = Vec::with_capacity(n as usize);
    for _ in 0..n as usize {
        let (tok, line) = t.expect_any("a channel name")?;
        let c = parse_channel(tok, line)?;
        if channels.contains(&c) {
            return Err(BvhError::Syntax {
                line,
                msg: format!("channel {tok} given twice"),
            });
        }
        channels.push(c);
    }
    let index = joints.len();
    joints.push(Joint {
        name: name.to_string(),
        parent,
        offset,
        channels,
        channel_start: 0,
        end_site: None,
    });
    loop {
        let (tok, line) = t.expect_any("`JOINT`, `End Site` or `}`")?;
        match tok.to_ascii_uppercase().as_str() {
            "JOINT" => parse_joint(t, joints, Some(index), depth + 1)?,
            "END" => {
                t.expect("Site")?;
                t.expect("{")?;
                t.expect("OFFSET")?;
                let end = Vec3::new(
                    t.number("End Site x")?,
                    t.number("End Site y")?,
                    t.number("End Site z")?,
                );
                t.expect("}")?;
                joints[index].end_site = Some(end);
            }
            "}" => return Ok(()),
            _ => {
                return Err(BvhError::Syntax {
                    line,
                    msg: format!(
                        "expected `JOINT`, `End Site` or `}}`, found `{}`",
                        clip_token(tok)
                    ),
                });
            }
        }
    }
}
