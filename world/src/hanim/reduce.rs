//! From a scene graph to an [`Avatar`]: read the first humanoid's skeleton
//! ([`skeleton`]), put it in the avatar frame (facing +Z, Y up, soles on
//! y = 0), choose the joint that serves each [`Part`], estimate what the
//! file lacks, and find the eye height.

use std::collections::{BTreeMap, HashSet};

use glam::{Affine3A, Mat3, Vec3};

use super::extremities;
use super::geometry;
use super::names::{self, candidates, normalise, swap_side};
use super::rest;
use super::scene::Scene;
use super::skeleton::{self, find_humanoid};
use super::{Avatar, Format, Humanoid, Joint, LoadError, Site, View};
use crate::body::{Body, EyeSource, Part};

/// Standing heights accepted, metres (children to giants; the real files
/// are 1.4–2.1 m).
pub const MIN_HEIGHT_M: f32 = 0.3;
pub const MAX_HEIGHT_M: f32 = 4.0;

// Anthropometric ratios to standing height H (Winter, "Biomechanics and
// Motor Control of Human Movement", segment-length figure after Drillis and
// Contini): eyes 0.936 H, hip joint about 0.53 H, ankle 0.039 H. The eyes
// sit about 2% above the skullbase joint (Joe's eyeball joints: 1.8%).
const EYE_OVER_SKULLBASE: f32 = 1.02;
const EYE_RATIO: f32 = 0.936;
const HIP_RATIO: f32 = 0.53;
const ANKLE_RATIO: f32 = 0.039;

fn fmt_v(v: Vec3) -> String {
    format!("({:.3}, {:.3}, {:.3})", v.x, v.y, v.z)
}

fn mean(v: &[Vec3]) -> Option<Vec3> {
    if v.is_empty() {
        None
    } else {
        Some(v.iter().copied().sum::<Vec3>() / v.len() as f32)
    }
}

/// Parses the paper's `eyeHeight=x` info string.
fn info_eye_height(info: &[String]) -> Option<(f32, String)> {
    info.iter().find_map(|s| {
        let (k, v) = s.split_once('=')?;
        if k.trim().eq_ignore_ascii_case("eyeheight") {
            Some((v.trim().parse::<f32>().unwrap_or(f32::NAN), s.clone()))
        } else {
            None
        }
    })
}

pub(super) fn reduce(scene: &Scene, format: Format, name_hint: &str) -> Result<Avatar, LoadError> {
    let found = find_humanoid(scene);
    let placeholders_in_file = found.placeholders;
    let h = found.humanoid.ok_or_else(|| LoadError::NoHumanoid {
        format: format.to_string(),
    })?;
    let p = &scene.protos;
    let mut warnings = Vec::new();

    let (w, rotated) = rest::read(p, &h)?;
    let hname = h
        .string(p, "name")
        .filter(|s| !s.is_empty())
        .or(h.def.clone())
        .unwrap_or_else(|| name_hint.to_string());
    if w.joints.is_empty() {
        return Err(LoadError::NoJoints {
            name: hname,
            line: h.line,
        });
    }
    if found.humanoids > 1 {
        warnings.push(format!(
            "the file holds {} humanoids; the first ({hname}, line {}) is used",
            found.humanoids, h.line
        ));
    }
    if placeholders_in_file > 0 {
        warnings.push(format!(
            "{placeholders_in_file} empty placeholder Joint nodes (no name, no centre) are ignored"
        ));
    }
    warnings.extend(rotated);

    let skeleton::Roles {
        mut roles,
        file_names,
        by_role,
        nonstandard,
    } = skeleton::roles(&w.joints, &mut warnings);
    let mut site_roles: Vec<String> = w.sites.iter().map(|s| normalise(&s.name)).collect();

    // The Humanoid's whole transform applies (a file may translate it to
    // put the feet on the floor); where it merely places the figure in a
    // world, the re-centring below undoes that.
    let scale = h.vec3(p, "scale")?.unwrap_or(Vec3::ONE);
    if scale.min_element() <= 0.0 {
        return Err(LoadError::BadValue {
            field: format!("{}.scale", h.kind),
            line: h.line,
            message: format!("{} must be positive in every axis", fmt_v(scale)),
        });
    }
    if (scale - Vec3::ONE).abs().max_element() > 1e-6 {
        warnings.push(format!("the Humanoid's scale {} is applied", fmt_v(scale)));
    }
    let xf = h.transform(p)?;
    // The whole way from the file's frame to the avatar frame, for the
    // geometry.
    let mut to_avatar = xf;
    let raw_geometry = geometry::Walk::read(p, &h, &w.joints)?;
    let mut jpos: Vec<Vec3> = w
        .joints
        .iter()
        .map(|j| xf.transform_point3(j.pos))
        .collect();
    let mut spos: Vec<Vec3> = w.sites.iter().map(|s| xf.transform_point3(s.pos)).collect();
    let mut vpos: Vec<Vec3> = w
        .views
        .iter()
        .map(|v| xf.transform_point3(v.rest))
        .collect();

    // Which joint (or site) serves each part.
    let mut served: BTreeMap<Part, (String, Vec3)> = BTreeMap::new();
    let mut served_joint: BTreeMap<Part, usize> = BTreeMap::new();
    for part in Part::ALL {
        for c in candidates(part) {
            if let Some(&i) = by_role.get(&c) {
                served.insert(part, (file_names[i].clone(), jpos[i]));
                served_joint.insert(part, i);
                break;
            }
            if let Some(i) = site_roles.iter().position(|r| *r == c) {
                served.insert(part, (w.sites[i].name.clone(), spos[i]));
                break;
            }
        }
    }
    // Where the back lacks LOA 1's joints, say which serve instead: motion
    // bends the back at whatever joint serves each part.
    let unusual: Vec<String> = [
        (Part::Pelvis, "sacroiliac"),
        (Part::LowerBack, "vl5"),
        (Part::Neck, "vc4"),
    ]
    .iter()
    .filter_map(|(part, want)| {
        let i = *by_role.get(
            candidates(*part)
                .iter()
                .find(|c| by_role.contains_key(*c))?,
        )?;
        (!by_role.contains_key(*want))
            .then(|| format!("{part:?} by {} (LOA 1 has {want})", roles[i]))
    })
    .collect();
    if !unusual.is_empty() {
        warnings.push(format!("the spine is not LOA 1's: {}", unusual.join(", ")));
    }
    let at = |served: &BTreeMap<Part, (String, Vec3)>, q: Part| served.get(&q).map(|x| x.1);
    let avg = |served: &BTreeMap<Part, (String, Vec3)>, qs: &[Part]| {
        mean(&qs.iter().filter_map(|q| at(served, *q)).collect::<Vec<_>>())
    };

    // Facing: up from the feet to the head, left from the right side to the
    // left; forward = left × up. Turn the figure to the avatar frame.
    use Part::*;
    let top = at(&served, Head)
        .or(at(&served, Neck))
        .or(at(&served, UpperBack))
        .or(avg(&served, &[LShoulder, RShoulder]));
    let bottom = avg(&served, &[LAnkle, RAnkle])
        .or(avg(&served, &[LKnee, RKnee]))
        .or(avg(&served, &[LHip, RHip]));
    let pairs = [
        (LHip, RHip),
        (LShoulder, RShoulder),
        (LKnee, RKnee),
        (LAnkle, RAnkle),
        (LElbow, RElbow),
    ];
    let lr: Vec<Vec3> = pairs
        .iter()
        .filter_map(|(l, r)| Some(at(&served, *l)? - at(&served, *r)?))
        .collect();
    let mut turned = Mat3::IDENTITY;
    let mut turn_warning = None;
    match (top, bottom, mean(&lr)) {
        (Some(t), Some(b), Some(left)) if (t - b).length() > 1e-4 && left.length() > 1e-5 => {
            let up = (t - b).normalize();
            let left = (left - up * left.dot(up)).normalize_or_zero();
            if left != Vec3::ZERO {
                let fwd = left.cross(up);
                let basis = Mat3::from_cols(left, up, fwd);
                let r = basis.transpose();
                let angle = glam::Quat::from_mat3(&r).to_axis_angle().1.abs();
                // The smaller way round: a quarter turn, not three quarters.
                let angle = if angle > std::f32::consts::PI {
                    std::f32::consts::TAU - angle
                } else {
                    angle
                };
                if angle > 10f32.to_radians() {
                    turn_warning = Some(warnings.len());
                    warnings.push(format!(
                        "the humanoid faces {} with up {} (not +Z with Y up): turned by {:.0}° into \
                         the avatar frame",
                        fmt_v(fwd),
                        fmt_v(up),
                        angle.to_degrees()
                    ));
                    turned = r;
                }
            }
        }
        _ => warnings.push(
            "cannot tell which way the humanoid faces (no head above paired legs or arms); \
             taken as it stands"
                .into(),
        ),
    }
    let apply = |v: &mut Vec<Vec3>, m: Mat3, d: Vec3| {
        for x in v.iter_mut() {
            *x = m * *x + d;
        }
    };
    let shift_all = |m: Mat3,
                     d: Vec3,
                     jpos: &mut Vec<Vec3>,
                     spos: &mut Vec<Vec3>,
                     vpos: &mut Vec<Vec3>,
                     served: &mut BTreeMap<Part, (String, Vec3)>| {
        apply(jpos, m, d);
        apply(spos, m, d);
        apply(vpos, m, d);
        for x in served.values_mut() {
            x.1 = m * x.1 + d;
        }
    };
    if turned != Mat3::IDENTITY {
        shift_all(
            turned,
            Vec3::ZERO,
            &mut jpos,
            &mut spos,
            &mut vpos,
            &mut served,
        );
        to_avatar = Affine3A::from_mat3(turned) * to_avatar;
    }
    // Both feet pointing backwards after that: the file's left and right
    // are swapped (the figure faced the way its names said it did not).
    // Turn it back and take each side's joints as the other side's.
    let toe_dir: Vec<f32> = [(LAnkle, LToes), (RAnkle, RToes)]
        .iter()
        .filter_map(|(a, t)| Some(at(&served, *t)?.z - at(&served, *a)?.z))
        .collect();
    if toe_dir.len() == 2 && toe_dir.iter().all(|d| *d < -0.01) {
        warnings.push(
            "the toes point backwards: the file's left and right are swapped (l_ joints on the \
             avatar's right); each side is taken as the other"
                .into(),
        );
        let half = Mat3::from_rotation_y(std::f32::consts::PI);
        // A half turn undone is no turn: that warning would only confuse.
        let net = glam::Quat::from_mat3(&(half * turned));
        if let Some(i) = turn_warning
            && net.w.abs() > 5f32.to_radians().cos()
        {
            warnings.remove(i);
        }
        shift_all(
            half,
            Vec3::ZERO,
            &mut jpos,
            &mut spos,
            &mut vpos,
            &mut served,
        );
        to_avatar = Affine3A::from_mat3(half) * to_avatar;
        served = served.into_iter().map(|(k, v)| (mirror(k), v)).collect();
        served_joint = served_joint
            .into_iter()
            .map(|(k, v)| (mirror(k), v))
            .collect();
        for r in roles.iter_mut().chain(site_roles.iter_mut()) {
            *r = swap_side(r);
        }
    }

    // The floor: soles on y = 0, origin between the feet.
    let hip_y = avg(&served, &[LHip, RHip]).map(|v| v.y);
    let ankles = avg(&served, &[LAnkle, RAnkle]);
    // Points of the foot below the ankle (toe joints, foot sites).
    let lowest_foot = [LToes, RToes]
        .iter()
        .filter_map(|q| at(&served, *q).map(|v| v.y))
        .chain(
            site_roles
                .iter()
                .zip(&spos)
                .filter(|(r, _)| {
                    r.contains("foot")
                        || r.contains("toe")
                        || r.contains("middistal")
                        || r.contains("metatars")
                })
                .map(|(_, v)| v.y),
        )
        .fold(f32::INFINITY, f32::min);
    let floor = match ankles {
        Some(a) => {
            let leg = hip_y.map_or(0.0, |hy| hy - a.y);
            // Ankle above the sole, from the leg's length (ankle 0.039 H,
            // hip 0.53 H); 7 cm without hips.
            let ankle_h = if leg > 0.0 {
                leg * ANKLE_RATIO / (HIP_RATIO - ANKLE_RATIO)
            } else {
                0.07
            };
            let on_floor = (0.02..=0.16).contains(&a.y)
                && (lowest_foot.is_infinite() || (-0.02..=0.05).contains(&lowest_foot));
            if on_floor {
                0.0
            } else {
                let f = a.y - ankle_h;
                warnings.push(format!(
                    "the feet are not on y = 0 (ankles at y = {:.3} m): {} {:.3} m so the soles \
                     are on the floor",
                    a.y,
                    if f > 0.0 { "lowered by" } else { "raised by" },
                    f.abs()
                ));
                f
            }
        }
        None => {
            let low = jpos.iter().map(|v| v.y).fold(f32::INFINITY, f32::min);
            warnings.push(format!(
                "no ankles: the lowest joint (y = {low:.3} m) is taken as the floor"
            ));
            low
        }
    };
    let centre = ankles.or(at(&served, Pelvis)).unwrap_or(Vec3::ZERO);
    let d = Vec3::new(-centre.x, -floor, -centre.z);
    shift_all(
        Mat3::IDENTITY,
        d,
        &mut jpos,
        &mut spos,
        &mut vpos,
        &mut served,
    );
    to_avatar = Affine3A::from_translation(d) * to_avatar;

    // Eye height: info, eye viewpoints, eye sites or joints, estimate.
    let is_eye = |r: &str| (r.contains("eye") && !r.contains("brow")) || r.contains("pupil");
    let eye_views: Vec<Vec3> = w
        .views
        .iter()
        .zip(&vpos)
        .filter(|(v, _)| {
            is_eye(&v.def.clone().unwrap_or_default().to_ascii_lowercase())
                || is_eye(&v.description.to_ascii_lowercase())
        })
        .map(|(_, p)| *p)
        .collect();
    let eye_points: Vec<Vec3> = site_roles
        .iter()
        .zip(&spos)
        .filter(|(r, _)| is_eye(r))
        .map(|(_, p)| *p)
        .chain(
            roles
                .iter()
                .zip(&jpos)
                .filter(|(r, _)| is_eye(r))
                .map(|(_, p)| *p),
        )
        .collect();
    let info = h.strings(p, "info");
    let mut eye: Option<(f32, EyeSource)> = None;
    if let Some((e, s)) = info_eye_height(&info) {
        let e = e * scale.y;
        let above_hips = hip_y.is_none_or(|hy| e > hy - floor);
        if e.is_finite() && (MIN_HEIGHT_M..=MAX_HEIGHT_M).contains(&e) && above_hips {
            eye = Some((e, EyeSource::Info));
        } else {
            warnings.push(format!(
                "the info string {s:?} is not a plausible eye height: ignored"
            ));
        }
    }
    if eye.is_none()
        && let Some(v) = mean(&eye_views)
    {
        eye = Some((v.y, EyeSource::Viewpoint));
    }
    if eye.is_none()
        && let Some(v) = mean(&eye_points)
    {
        eye = Some((v.y, EyeSource::Site));
    }
    let eye = match eye {
        Some(e) => e,
        None => {
            // The crown (a skull_tip site) gives the height itself; else
            // the skullbase joint, else the hips.
            let crown = site_roles
                .iter()
                .position(|r| {
                    matches!(
                        r.as_str(),
                        "skull_tip" | "vertex" | "skull_vertex_pt" | "skull_vertex"
                    )
                })
                .map(|i| spos[i].y)
                .filter(|y| at(&served, Head).is_none_or(|hd| *y > hd.y));
            let est = crown
                .map(|y| y * EYE_RATIO)
                .or_else(|| at(&served, Head).map(|v| v.y * EYE_OVER_SKULLBASE))
                .or_else(|| Some(avg(&served, &[LHip, RHip])?.y / HIP_RATIO * EYE_RATIO));
            match est {
                Some(e) => (e, EyeSource::Estimated),
                None => {
                    return Err(LoadError::ImplausibleSize {
                        height_m: 0.0,
                        min_m: MIN_HEIGHT_M,
                        max_m: MAX_HEIGHT_M,
                        hint: "the humanoid has neither a head (skullbase) nor hips to measure it \
                               by, and no eyeHeight= info string"
                            .into(),
                    });
                }
            }
        }
    };

    // Parts the file lacks but motion wants, estimated from the rest.
    let height_est = avg(&served, &[LHip, RHip])
        .map(|v| v.y / HIP_RATIO)
        .unwrap_or(eye.0 / EYE_RATIO);
    let sk = extremities::Skeleton {
        joints: &w.joints,
        jpos: &jpos,
        names: &file_names,
        sites: &w.sites,
        spos: &spos,
        site_roles: &site_roles,
    };
    let served_parts = extremities::Served {
        served: &mut served,
        joint: &mut served_joint,
    };
    let extremities::Settled {
        rest,
        estimated,
        warnings: found,
    } = extremities::settle(&sk, served_parts, height_est);
    let idle: Vec<&str> = nonstandard
        .iter()
        .filter(|i| !served_joint.values().any(|j| j == *i))
        .map(|i| file_names[*i].as_str())
        .collect();
    if !idle.is_empty() {
        warnings.push(format!(
            "{} joints have no standard H-Anim name and serve no part: {}",
            idle.len(),
            idle.join(", ")
        ));
    }
    warnings.extend(found);
    let mut body = Body {
        rest,
        served_by: served.iter().map(|(k, v)| (*k, v.0.clone())).collect(),
        eye_height: eye.0,
        eye_source: eye.1,
        crown: None,
    };
    // The geometry rides on the part each joint serves, else on its
    // nearest ancestor's (fingers, extra spine joints), else the root.
    let root = body.rest.keys().next().copied().unwrap_or(Pelvis);
    let mut part_of: Vec<Option<Part>> = vec![None; w.joints.len()];
    for (i, j) in w.joints.iter().enumerate() {
        let own = served_joint
            .iter()
            .filter(|(_, k)| **k == i)
            .map(|(q, _)| *q)
            .max();
        part_of[i] = own.or(j.parent.and_then(|k| part_of[k]));
    }
    let part_of: Vec<Part> = part_of.into_iter().map(|q| q.unwrap_or(root)).collect();
    warnings.extend(raw_geometry.notes.iter().cloned());
    let geometry = geometry::finish(raw_geometry, to_avatar, &part_of, &body);
    // Its top is the crown, when above the eyes and not far above what
    // the joints suggest.
    let estimate = body.measures().standing_height;
    let top = geometry
        .surfaces
        .iter()
        .flat_map(|s| s.positions.iter().map(|p| p.y))
        .fold(f32::NAN, f32::max);
    if top.is_finite() && top > body.eye_height {
        if top <= estimate * 1.3 {
            body.crown = Some(top);
        } else {
            warnings.push(format!(
                "the geometry reaches y = {top:.3} m, far above the {estimate:.3} m the joints \
                 suggest: the standing height is taken from the joints"
            ));
        }
    }
    let m = body.measures();
    if !(MIN_HEIGHT_M..=MAX_HEIGHT_M).contains(&m.standing_height) || !m.standing_height.is_finite()
    {
        return Err(LoadError::ImplausibleSize {
            height_m: m.standing_height,
            min_m: MIN_HEIGHT_M,
            max_m: MAX_HEIGHT_M,
            hint:
                "if the file is in centimetres or inches, set the Humanoid's scale (0.01, 0.0254)"
                    .into(),
        });
    }
    if !(1.4..=2.1).contains(&m.standing_height) {
        warnings.push(format!(
            "standing {:.2} m tall, outside the adult range 1.4–2.1 m: check the Humanoid's scale",
            m.standing_height
        ));
    }
    let missing = body.missing_for_walking();
    if !missing.is_empty() {
        warnings.push(format!(
            "cannot walk: no joint found for {}",
            missing
                .iter()
                .map(|q| format!("{q:?} (looked for {})", candidates(*q).join(" or ")))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }

    let present: HashSet<String> = by_role.keys().cloned().collect();
    let (loa, loa_missing) = names::level_of_articulation(&present);
    let anatomical = roles.iter().any(|r| {
        r.contains("talocrural")
            || r.contains("radiocarpal")
            || r.contains("carpal_")
            || r.contains("tarsal_")
            || r.contains("phalangeal")
    });
    let version = h.string(p, "version").unwrap_or_default();
    let hanim_version = if version.trim().is_empty() {
        format!(
            "unspecified (names as H-Anim {})",
            if anatomical { "2" } else { "1" }
        )
    } else {
        version
    };

    let joints: Vec<Joint> = w
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| Joint {
            name: file_names[i].clone(),
            def: j.def.clone(),
            role: roles[i].clone(),
            parent: j.parent,
            rest: jpos[i],
            line: j.line,
        })
        .collect();
    let sites: Vec<Site> = w
        .sites
        .iter()
        .enumerate()
        .map(|(i, s)| Site {
            name: s.name.clone(),
            def: s.def.clone(),
            role: site_roles[i].clone(),
            joint: s.joint,
            rest: spos[i],
        })
        .collect();
    let viewpoints: Vec<View> = w
        .views
        .iter()
        .zip(&vpos)
        .map(|(v, p)| View {
            rest: *p,
            ..v.clone()
        })
        .collect();
    Ok(Avatar {
        geometry,
        humanoid: Humanoid {
            name: hname,
            version: hanim_version,
            info,
            scale,
            joints,
            sites,
            viewpoints,
            line: h.line,
        },
        body,
        warnings,
        format,
        loa,
        loa_missing,
        estimated,
    })
}

/// The same part on the other side.
fn mirror(p: Part) -> Part {
    use Part::*;
    match p {
        LHip => RHip,
        LKnee => RKnee,
        LAnkle => RAnkle,
        LToes => RToes,
        LShoulder => RShoulder,
        LElbow => RElbow,
        LWrist => RWrist,
        LHandTip => RHandTip,
        RHip => LHip,
        RKnee => LKnee,
        RAnkle => LAnkle,
        RToes => LToes,
        RShoulder => LShoulder,
        RElbow => LElbow,
        RWrist => LWrist,
        RHandTip => LHandTip,
        other => other,
    }
}
