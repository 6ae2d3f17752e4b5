//! Variants of the default avatar, so a room of bots is told apart at a
//! glance: the same file with a Humanoid scale (height 1.58–1.90 m, build
//! 0.85–1.2 times as broad) and its Materials recoloured (skin tones,
//! shirts, trousers, shoes from fixed palettes). Pure text in, text out.

use super::DEFAULT_AVATAR_X3D;

/// Skin tones, light to dark (sRGB).
const SKIN: [&str; 6] = [
    "0.96 0.80 0.69",
    "0.87 0.68 0.56",
    "0.78 0.57 0.44",
    "0.63 0.44 0.31",
    "0.47 0.31 0.21",
    "0.33 0.21 0.14",
];
const SHIRT: [&str; 8] = [
    "0.75 0.35 0.2",
    "0.2 0.45 0.75",
    "0.85 0.75 0.2",
    "0.3 0.6 0.35",
    "0.6 0.25 0.6",
    "0.9 0.9 0.88",
    "0.15 0.15 0.18",
    "0.85 0.4 0.55",
];
const TROUSERS: [&str; 5] = [
    "0.2 0.25 0.45",
    "0.12 0.12 0.14",
    "0.45 0.38 0.28",
    "0.3 0.32 0.3",
    "0.55 0.5 0.42",
];
const SHOES: [&str; 3] = ["0.15 0.1 0.08", "0.05 0.05 0.05", "0.6 0.58 0.55"];

/// The default avatar's Materials, as the file writes them.
const LOOKS: [(&str, &str); 4] = [
    ("skin_look", "0.87 0.68 0.56"),
    ("cloth_look", "0.2 0.25 0.45"),
    ("shoe_look", "0.15 0.1 0.08"),
    ("shirt_look", "0.75 0.35 0.2"),
];

/// The fractional part of `k` times an irrational step: spread evenly.
fn spread(k: usize, step: f64) -> f64 {
    (k as f64 * step).fract()
}

/// Variant `k` of the default avatar (variant 0 is not the default
/// itself: every variant is scaled and recoloured), as X3D text.
#[must_use]
pub fn default_variant(k: usize) -> String {
    let text = String::from_utf8_lossy(DEFAULT_AVATAR_X3D).into_owned();
    let height = 0.90 + 0.185 * spread(k + 1, 0.618_034);
    let build = 0.85 + 0.35 * spread(k + 1, 0.414_214);
    let picks = [
        SKIN[(k * 5 + 1) % SKIN.len()],
        TROUSERS[(k * 3 + 1) % TROUSERS.len()],
        SHOES[k % SHOES.len()],
        SHIRT[(k * 3 + 1) % SHIRT.len()],
    ];
    let mut out = text.replacen(
        "<HAnimHumanoid ",
        &format!("<HAnimHumanoid scale=\"{build:.3} {height:.3} {build:.3}\" "),
        1,
    );
    for ((def, colour), pick) in LOOKS.iter().zip(picks) {
        out = out.replacen(
            &format!("DEF=\"{def}\"><Material diffuseColor=\"{colour}\""),
            &format!("DEF=\"{def}\"><Material diffuseColor=\"{pick}\""),
            1,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hanim::{glb, parse};

    #[test]
    fn the_file_has_the_materials_variants_recolour() {
        let text = String::from_utf8_lossy(DEFAULT_AVATAR_X3D);
        for (def, colour) in LOOKS {
            let m = format!("DEF=\"{def}\"><Material diffuseColor=\"{colour}\"");
            assert_eq!(text.matches(&m).count(), 1, "{m}");
        }
        assert_eq!(text.matches("<HAnimHumanoid ").count(), 1);
    }

    #[test]
    fn variants_differ_in_colour_and_height_within_human_ranges() {
        let mut seen: Vec<(f32, Vec<String>)> = Vec::new();
        for k in 0..8 {
            let a = parse(default_variant(k).as_bytes(), "bot").unwrap();
            let h = a.measures().standing_height;
            assert!((1.55..=1.92).contains(&h), "variant {k}: {h} m");
            assert!(a.can_walk());
            let g = glb::write(&a).unwrap();
            assert!(
                (g.height - h).abs() < 0.02,
                "variant {k}: mesh {}",
                g.height
            );
            let (doc, _) = glb::unpack(&g.bytes).unwrap();
            let colours: Vec<String> = doc["materials"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["pbrMetallicRoughness"]["baseColorFactor"].to_string())
                .collect();
            for (j, (oh, oc)) in seen.iter().enumerate() {
                assert!((h - oh).abs() > 0.01, "variants {j} and {k}: {h} vs {oh}");
                assert_ne!(&colours, oc, "variants {j} and {k} wear the same colours");
            }
            seen.push((h, colours));
        }
        let default = glb::write(&crate::hanim::default_avatar()).unwrap();
        assert_ne!(
            glb::write(&parse(default_variant(0).as_bytes(), "b").unwrap())
                .unwrap()
                .bytes,
            default.bytes
        );
    }
}
