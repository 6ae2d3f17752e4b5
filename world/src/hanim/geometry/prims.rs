//! The VRML97 / X3D primitives (Box, Sphere, Cylinder, Cone) as triangle
//! meshes in their own frame, centred on the origin, with the normals and
//! texture coordinates the specifications give them.

use std::f32::consts::{PI, TAU};

use glam::{Vec2, Vec3};

use super::Mesh;

/// Segments around a round primitive.
pub const SLICES: u32 = 24;
/// Bands from pole to pole of a sphere.
pub const STACKS: u32 = 12;

fn push(m: &mut Mesh, p: Vec3, n: Vec3, uv: Vec2) -> u32 {
    let i = m.positions.len() as u32;
    m.positions.push(p);
    m.normals.push(n);
    if let Some(u) = m.uvs.as_mut() {
        u.push(uv);
    }
    m.source.push(i);
    i
}

fn empty() -> Mesh {
    Mesh {
        uvs: Some(Vec::new()),
        ..Mesh::default()
    }
}

/// A box of `size` (x, y, z): 6 faces of 4 vertices each.
#[must_use]
pub fn cuboid(size: Vec3) -> Mesh {
    let h = size * 0.5;
    let mut m = empty();
    // Each face: its normal and two axes (u to the right, v up, seen from
    // outside).
    let faces = [
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::NEG_X, Vec3::Y),
        (Vec3::X, Vec3::NEG_Z, Vec3::Y),
        (Vec3::NEG_X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::X, Vec3::NEG_Z),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
    ];
    for (n, u, v) in faces {
        let base = m.positions.len() as u32;
        for (s, t) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
            let p = (n + u * (2.0 * s - 1.0) + v * (2.0 * t - 1.0)) * h;
            push(&mut m, p, n, Vec2::new(s, t));
        }
        m.triangles.push([base, base + 1, base + 2]);
        m.triangles.push([base, base + 2, base + 3]);
    }
    m
}

/// A sphere of `radius`: `STACKS + 1` rings of `SLICES + 1` vertices (the
/// seam is doubled for its texture coordinates).
#[must_use]
pub fn sphere(radius: f32) -> Mesh {
    let mut m = empty();
    for i in 0..=STACKS {
        let theta = PI * i as f32 / STACKS as f32;
        for j in 0..=SLICES {
            let phi = TAU * j as f32 / SLICES as f32;
            // The seam at the back (−Z), texture s rising anticlockwise
            // seen from above, as VRML's sphere.
            let n = Vec3::new(
                -theta.sin() * phi.sin(),
                theta.cos(),
                -theta.sin() * phi.cos(),
            );
            let uv = Vec2::new(j as f32 / SLICES as f32, 1.0 - i as f32 / STACKS as f32);
            push(&mut m, n * radius, n, uv);
        }
    }
    let row = SLICES + 1;
    for i in 0..STACKS {
        for j in 0..SLICES {
            let a = i * row + j;
            let (b, c, d) = (a + row, a + row + 1, a + 1);
            if i > 0 {
                m.triangles.push([a, b, d]);
            }
            if i + 1 < STACKS {
                m.triangles.push([d, b, c]);
            }
        }
    }
    m
}

/// A disc at height `y` facing `up` (or down), `SLICES + 2` vertices.
fn cap(m: &mut Mesh, radius: f32, y: f32, up: bool) {
    let n = if up { Vec3::Y } else { Vec3::NEG_Y };
    let centre = push(m, Vec3::new(0.0, y, 0.0), n, Vec2::splat(0.5));
    let first = m.positions.len() as u32;
    for j in 0..=SLICES {
        let phi = TAU * j as f32 / SLICES as f32;
        let (x, z) = (-phi.sin(), -phi.cos());
        let uv = Vec2::new(0.5 + 0.5 * x, 0.5 + if up { -0.5 } else { 0.5 } * z);
        push(m, Vec3::new(x * radius, y, z * radius), n, uv);
    }
    for j in 0..SLICES {
        let (a, b) = (first + j, first + j + 1);
        m.triangles
            .push(if up { [centre, a, b] } else { [centre, b, a] });
    }
}

/// A cylinder along Y: side `2 (SLICES + 1)` vertices, each cap
/// `SLICES + 2`.
#[must_use]
pub fn cylinder(radius: f32, height: f32, bottom: bool, side: bool, top: bool) -> Mesh {
    let mut m = empty();
    let h = height * 0.5;
    if side {
        let first = m.positions.len() as u32;
        for j in 0..=SLICES {
            let phi = TAU * j as f32 / SLICES as f32;
            let n = Vec3::new(-phi.sin(), 0.0, -phi.cos());
            let s = j as f32 / SLICES as f32;
            push(&mut m, n * radius + Vec3::Y * h, n, Vec2::new(s, 1.0));
            push(&mut m, n * radius - Vec3::Y * h, n, Vec2::new(s, 0.0));
        }
        for j in 0..SLICES {
            let (t0, b0, t1, b1) = (
                first + 2 * j,
                first + 2 * j + 1,
                first + 2 * j + 2,
                first + 2 * j + 3,
            );
            m.triangles.push([t0, b0, b1]);
            m.triangles.push([t0, b1, t1]);
        }
    }
    if top {
        cap(&mut m, radius, h, true);
    }
    if bottom {
        cap(&mut m, radius, -h, false);
    }
    m
}

/// A cone along Y, apex up: side `2 (SLICES + 1)` vertices (an apex per
/// slice, so the normals follow the slope), bottom `SLICES + 2`.
#[must_use]
pub fn cone(radius: f32, height: f32, bottom: bool, side: bool) -> Mesh {
    let mut m = empty();
    let h = height * 0.5;
    if side {
        let first = m.positions.len() as u32;
        let slope = |phi: f32| {
            Vec3::new(-phi.sin() * height, radius, -phi.cos() * height).normalize_or(Vec3::Y)
        };
        for j in 0..=SLICES {
            let phi = TAU * j as f32 / SLICES as f32;
            let s = j as f32 / SLICES as f32;
            let rim = Vec3::new(-phi.sin() * radius, -h, -phi.cos() * radius);
            push(&mut m, rim, slope(phi), Vec2::new(s, 0.0));
            let mid = phi + TAU / SLICES as f32 * 0.5;
            push(&mut m, Vec3::Y * h, slope(mid), Vec2::new(s, 1.0));
        }
        for j in 0..SLICES {
            let (r0, apex, r1) = (first + 2 * j, first + 2 * j + 1, first + 2 * j + 2);
            m.triangles.push([r0, r1, apex]);
        }
    }
    if bottom {
        cap(&mut m, radius, -h, false);
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every triangle faces away from the centre, every normal is unit
    /// length and points outward.
    fn outward(m: &Mesh) {
        assert!(!m.triangles.is_empty());
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.length() > 1e-9, "degenerate triangle {t:?}");
            assert!(n.dot((a + b + c) / 3.0) > 0.0, "inward triangle {t:?}");
        }
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!((n.length() - 1.0).abs() < 1e-5);
            assert!(n.dot(*p) > 0.0, "{p} {n}");
        }
        assert_eq!(m.uvs.as_ref().map(Vec::len), Some(m.positions.len()));
    }

    #[test]
    fn primitives_have_the_expected_sizes_and_face_out() {
        let b = cuboid(Vec3::new(0.3, 0.16, 0.2));
        assert_eq!((b.positions.len(), b.triangles.len()), (24, 12));
        let max = b.positions.iter().fold(Vec3::ZERO, |a, p| a.max(*p));
        assert!((max - Vec3::new(0.15, 0.08, 0.1)).length() < 1e-6, "{max}");
        outward(&b);

        let s = sphere(0.5);
        let (n, k) = (SLICES as usize, STACKS as usize);
        assert_eq!(s.positions.len(), (k + 1) * (n + 1));
        // Two triangles a quad, one at each pole's band.
        assert_eq!(s.triangles.len(), 2 * n * k - 2 * n);
        assert!(s.positions.iter().all(|p| (p.length() - 0.5).abs() < 1e-5));
        outward(&s);

        let c = cylinder(0.1, 0.4, true, true, true);
        assert_eq!(c.positions.len(), 2 * (n + 1) + 2 * (n + 2));
        assert_eq!(c.triangles.len(), 2 * n + 2 * n);
        let ys = c.positions.iter().map(|p| p.y);
        assert!((ys.fold(f32::MIN, f32::max) - 0.2).abs() < 1e-6);
        outward(&c);
        let open = cylinder(0.1, 0.4, false, true, false);
        assert_eq!(open.triangles.len(), 2 * n);

        let k = cone(0.2, 0.5, true, true);
        assert_eq!(k.positions.len(), 2 * (n + 1) + n + 2);
        assert_eq!(k.triangles.len(), n + n);
        // The cone's centre of volume is below the origin: test outwardness
        // about it.
        let mut shifted = k.clone();
        for p in &mut shifted.positions {
            *p += Vec3::Y * 0.125;
        }
        for t in &shifted.triangles {
            let [a, b, c] = t.map(|i| shifted.positions[i as usize]);
            assert!((b - a).cross(c - a).dot((a + b + c) / 3.0) > 0.0);
        }
    }
}
