//! The scene graph both readers produce: nodes with named fields, shared
//! through DEF/USE, untyped until the humanoid reader asks for a field as a
//! vector, a rotation or a string.
//!
//! VRML97 fields arrive as typed tokens; X3D attributes arrive as raw text
//! and are parsed when read. Either way a field that is not what it should
//! be is a [`LoadError::BadValue`] naming the field and line.

use std::collections::HashMap;
use std::rc::Rc;

use glam::{Affine3A, DAffine3, DQuat, DVec3, Quat, Vec3};

use super::LoadError;

pub type NodeRef = Rc<Node>;

/// One node: its type name (`Joint`, `HAnimJoint`, `Transform`, a PROTO
/// name…), its DEF name, where it starts, and its fields in file order.
#[derive(Debug, Default)]
pub struct Node {
    pub kind: String,
    pub def: Option<String>,
    pub line: u32,
    pub fields: Vec<(String, Value)>,
    /// Longest chain of nodes below and including this one, through USEs.
    pub depth: u32,
}

/// Deepest node graph accepted. Text nesting is bounded by the readers;
/// this bounds what USE can build from it (a DEF'd deep subtree used inside
/// another, again and again), so walking or dropping a graph never runs
/// out of stack.
pub const MAX_GRAPH_DEPTH: u32 = 1000;

#[derive(Debug, Clone)]
pub enum Value {
    Nums(Vec<f64>),
    Strs(Vec<String>),
    Bools(Vec<bool>),
    /// SFNode or MFNode (NULL is an empty list).
    Nodes(Vec<NodeRef>),
    /// `IS name` inside a PROTO body.
    Is(String),
    /// An empty list `[ ]`, of any type.
    Empty,
    /// An X3D attribute, parsed when read.
    Raw(String),
}

/// The PROTO and EXTERNPROTO interfaces a VRML file declares: their field
/// defaults stand in for fields an instance leaves out.
#[derive(Debug, Default)]
pub struct Protos {
    pub defaults: HashMap<String, Vec<(String, Value)>>,
}

/// A parsed file: the top-level nodes in order, and the declared PROTOs.
#[derive(Debug, Default)]
pub struct Scene {
    pub roots: Vec<NodeRef>,
    pub protos: Protos,
}

fn parse_nums(raw: &str) -> Option<Vec<f64>> {
    raw.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f64>().ok())
        .collect()
}

/// An X3D MFString: `"a" "b"`, with `\"` escapes; a bare word is one string.
pub fn parse_mfstring(raw: &str) -> Vec<String> {
    let t = raw.trim();
    if !t.starts_with('"') {
        return if t.is_empty() {
            Vec::new()
        } else {
            vec![t.to_string()]
        };
    }
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut inside = false;
    let mut chars = t.chars();
    while let Some(c) = chars.next() {
        match (inside, c) {
            (false, '"') => inside = true,
            (true, '"') => {
                out.push(std::mem::take(&mut cur));
                inside = false;
            }
            (true, '\\') => {
                if let Some(n) = chars.next() {
                    cur.push(n);
                }
            }
            (true, c) => cur.push(c),
            (false, _) => {}
        }
    }
    if inside {
        out.push(cur);
    }
    out
}

impl Node {
    /// A node whose depth is computed from its children.
    ///
    /// # Errors
    ///
    /// [`LoadError::TooDeep`] beyond [`MAX_GRAPH_DEPTH`].
    pub fn new(
        kind: String,
        def: Option<String>,
        line: u32,
        fields: Vec<(String, Value)>,
    ) -> Result<Node, LoadError> {
        let below = fields
            .iter()
            .flat_map(|(_, v)| match v {
                Value::Nodes(v) => v.as_slice(),
                _ => &[],
            })
            .map(|c| c.depth)
            .max()
            .unwrap_or(0);
        let depth = below + 1;
        if depth > MAX_GRAPH_DEPTH {
            return Err(LoadError::TooDeep {
                line,
                limit: MAX_GRAPH_DEPTH as usize,
            });
        }
        Ok(Node {
            kind,
            def,
            line,
            fields,
            depth,
        })
    }

    /// The field's value: the node's own (the last if repeated), else the
    /// PROTO's declared default.
    pub fn get<'a>(&'a self, protos: &'a Protos, name: &str) -> Option<&'a Value> {
        self.fields
            .iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v)
            .or_else(|| {
                protos
                    .defaults
                    .get(&self.kind)?
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, v)| v)
            })
    }

    /// A field of numbers (SFFloat, MFInt32, MFVec3f … flattened), or
    /// `None` when absent.
    ///
    /// # Errors
    ///
    /// [`LoadError::BadValue`] when the field holds something else or a
    /// number that is not finite.
    pub fn numbers(&self, protos: &Protos, name: &str) -> Result<Option<Vec<f64>>, LoadError> {
        let bad = |message: String| LoadError::BadValue {
            field: format!("{}.{name}", self.kind),
            line: self.line,
            message,
        };
        let nums = match self.get(protos, name) {
            None | Some(Value::Is(_)) | Some(Value::Empty) => return Ok(None),
            Some(Value::Nums(v)) => v.clone(),
            Some(Value::Raw(r)) => {
                parse_nums(r).ok_or_else(|| bad(format!("{r:?} is not a list of numbers")))?
            }
            Some(other) => return Err(bad(format!("expected numbers, found {other:?}"))),
        };
        if let Some(x) = nums.iter().find(|x| !x.is_finite()) {
            return Err(bad(format!("{x} is not a finite number")));
        }
        Ok(Some(nums))
    }

    fn fixed(&self, protos: &Protos, name: &str, n: usize) -> Result<Option<Vec<f32>>, LoadError> {
        let Some(v) = self.numbers(protos, name)? else {
            return Ok(None);
        };
        if v.len() != n {
            return Err(LoadError::BadValue {
                field: format!("{}.{name}", self.kind),
                line: self.line,
                message: format!("expected {n} numbers, found {}", v.len()),
            });
        }
        let out: Vec<f32> = v.iter().map(|x| *x as f32).collect();
        if out.iter().any(|x| !x.is_finite()) {
            return Err(LoadError::BadValue {
                field: format!("{}.{name}", self.kind),
                line: self.line,
                message: "a number is too large for single precision".into(),
            });
        }
        Ok(Some(out))
    }

    /// An SFVec3f field, or `None` when absent.
    pub fn vec3(&self, protos: &Protos, name: &str) -> Result<Option<Vec3>, LoadError> {
        Ok(self
            .fixed(protos, name, 3)?
            .map(|v| Vec3::new(v[0], v[1], v[2])))
    }

    /// An SFRotation field (axis, angle) as a quaternion; a zero axis is no
    /// rotation.
    pub fn rotation(&self, protos: &Protos, name: &str) -> Result<Option<Quat>, LoadError> {
        Ok(self.fixed(protos, name, 4)?.map(|v| {
            let axis = Vec3::new(v[0], v[1], v[2]);
            if axis.length_squared() < 1e-12 {
                Quat::IDENTITY
            } else {
                Quat::from_axis_angle(axis.normalize(), v[3])
            }
        }))
    }

    /// An SFFloat (or SFInt32), or `None` when absent.
    ///
    /// # Errors
    ///
    /// [`LoadError::BadValue`] when the field is not one number.
    pub fn number(&self, protos: &Protos, name: &str) -> Result<Option<f32>, LoadError> {
        Ok(self.fixed(protos, name, 1)?.map(|v| v[0]))
    }

    /// An SFBool (`TRUE` / `FALSE` in VRML, `true` / `false` in X3D), or
    /// `None` when absent or unreadable.
    pub fn boolean(&self, protos: &Protos, name: &str) -> Option<bool> {
        match self.get(protos, name)? {
            Value::Bools(v) => v.first().copied(),
            Value::Raw(r) => match r.trim() {
                "true" | "TRUE" => Some(true),
                "false" | "FALSE" => Some(false),
                _ => None,
            },
            _ => None,
        }
    }

    /// An SFString (the first string of an MFString).
    pub fn string(&self, protos: &Protos, name: &str) -> Option<String> {
        match self.get(protos, name)? {
            Value::Strs(v) => v.first().cloned(),
            Value::Raw(r) => Some(r.clone()),
            _ => None,
        }
    }

    /// An MFString.
    pub fn strings(&self, protos: &Protos, name: &str) -> Vec<String> {
        match self.get(protos, name) {
            Some(Value::Strs(v)) => v.clone(),
            Some(Value::Raw(r)) => parse_mfstring(r),
            _ => Vec::new(),
        }
    }

    /// The nodes of an SFNode / MFNode field.
    pub fn nodes<'a>(&'a self, protos: &'a Protos, name: &str) -> &'a [NodeRef] {
        match self.get(protos, name) {
            Some(Value::Nodes(v)) => v,
            _ => &[],
        }
    }

    /// Every node held by any field, in file order.
    pub fn all_children(&self) -> impl Iterator<Item = (&str, &NodeRef)> {
        self.fields.iter().flat_map(|(n, v)| {
            let list: &[NodeRef] = match v {
                Value::Nodes(v) => v,
                _ => &[],
            };
            list.iter().map(move |c| (n.as_str(), c))
        })
    }

    /// The VRML Transform of this node's translation, rotation, scale,
    /// scaleOrientation and center fields: T·C·R·SR·S·SR⁻¹·C⁻¹ (VRML97
    /// §6.52; X3D's Transform and HAnim nodes are the same).
    pub fn transform(&self, protos: &Protos) -> Result<Affine3A, LoadError> {
        Ok(self.transform64(protos, true)?.as_affine3a())
    }

    /// As [`Node::transform`], in double precision (a deep chain of
    /// joints composes without losing the millimetres), and without
    /// `rotation` when `rotate` is false (T·C·SR·S·SR⁻¹·C⁻¹: a joint's rest
    /// frame when its rotation is a pose).
    pub fn transform64(&self, protos: &Protos, rotate: bool) -> Result<DAffine3, LoadError> {
        let v = |name: &str| -> Result<Option<DVec3>, LoadError> {
            Ok(self
                .fixed64(protos, name, 3)?
                .map(|v| DVec3::new(v[0], v[1], v[2])))
        };
        let q = |name: &str| -> Result<DQuat, LoadError> {
            Ok(match self.fixed64(protos, name, 4)? {
                Some(v) => {
                    let axis = DVec3::new(v[0], v[1], v[2]);
                    if axis.length_squared() < 1e-12 {
                        DQuat::IDENTITY
                    } else {
                        DQuat::from_axis_angle(axis.normalize(), v[3])
                    }
                }
                None => DQuat::IDENTITY,
            })
        };
        let t = v("translation")?.unwrap_or(DVec3::ZERO);
        let c = v("center")?.unwrap_or(DVec3::ZERO);
        let r = if rotate {
            q("rotation")?
        } else {
            DQuat::IDENTITY
        };
        let s = v("scale")?.unwrap_or(DVec3::ONE);
        let so = q("scaleOrientation")?;
        Ok(DAffine3::from_translation(t + c)
            * DAffine3::from_quat(r * so)
            * DAffine3::from_scale(s)
            * DAffine3::from_quat(so.inverse())
            * DAffine3::from_translation(-c))
    }

    /// A field of `n` numbers in double precision, checked as
    /// [`Node::vec3`] checks it (each must fit single precision too).
    fn fixed64(
        &self,
        protos: &Protos,
        name: &str,
        n: usize,
    ) -> Result<Option<Vec<f64>>, LoadError> {
        if self.fixed(protos, name, n)?.is_none() {
            return Ok(None);
        }
        self.numbers(protos, name)
    }

    /// True when the node has no fields at all (`Joint {}`).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mfstrings_and_numbers_from_attributes() {
        assert_eq!(
            parse_mfstring(r#""a b" "c\"d""#),
            vec!["a b".to_string(), "c\"d".to_string()]
        );
        assert_eq!(parse_mfstring("plain"), vec!["plain".to_string()]);
        assert_eq!(parse_nums(".1, 2 -3e1"), Some(vec![0.1, 2.0, -30.0]));
        assert_eq!(parse_nums("1 x"), None);
    }

    #[test]
    fn transform_applies_center_and_scale() {
        let n = Node {
            kind: "Transform".into(),
            fields: vec![
                ("translation".into(), Value::Raw("1 0 0".into())),
                ("scale".into(), Value::Raw("2 2 2".into())),
                ("center".into(), Value::Raw("0 1 0".into())),
            ],
            ..Node::default()
        };
        let m = n.transform(&Protos::default()).unwrap();
        let p = m.transform_point3(Vec3::new(0.0, 2.0, 0.0));
        assert!((p - Vec3::new(1.0, 3.0, 0.0)).length() < 1e-6, "{p}");
        let bad = Node {
            kind: "Joint".into(),
            fields: vec![("center".into(), Value::Nums(vec![1.0, f64::INFINITY, 0.0]))],
            ..Node::default()
        };
        assert!(matches!(
            bad.vec3(&Protos::default(), "center"),
            Err(LoadError::BadValue { .. })
        ));
    }
}
