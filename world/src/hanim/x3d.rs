//! X3D XML (ISO/IEC 19776-1) into the same scene graph as VRML97: each
//! element a node, each attribute a raw field parsed when read, child
//! elements gathered into the field their `containerField` names. DEF/USE
//! follow document order; `ProtoInstance` becomes a node of the prototype's
//! name with its `fieldValue`s, so ProtoDeclare'd H-Anim nodes read too.

use std::collections::HashMap;
use std::rc::Rc;

use super::LoadError;
use super::scene::{Node, NodeRef, Protos, Scene, Value};
use super::vrml::MAX_DEPTH;

struct Reader<'a> {
    doc: &'a roxmltree::Document<'a>,
    defs: HashMap<String, NodeRef>,
    defining: Vec<String>,
}

/// Elements that carry no scene content.
fn skipped(tag: &str) -> bool {
    matches!(
        tag,
        "head"
            | "meta"
            | "component"
            | "unit"
            | "ROUTE"
            | "ProtoDeclare"
            | "ExternProtoDeclare"
            | "IS"
            | "connect"
            | "IMPORT"
            | "EXPORT"
    )
}

fn push_child(fields: &mut Vec<(String, Value)>, container: &str, child: NodeRef) {
    if let Some((_, Value::Nodes(v))) = fields.iter_mut().find(|(n, _)| n == container) {
        v.push(child);
    } else {
        fields.push((container.to_string(), Value::Nodes(vec![child])));
    }
}

impl<'a> Reader<'a> {
    fn line(&self, n: roxmltree::Node) -> u32 {
        self.doc.text_pos_at(n.range().start).row
    }

    fn element(&mut self, e: roxmltree::Node, depth: usize) -> Result<NodeRef, LoadError> {
        let line = self.line(e);
        if depth > MAX_DEPTH {
            return Err(LoadError::TooDeep {
                line,
                limit: MAX_DEPTH,
            });
        }
        if let Some(name) = e.attribute("USE") {
            if self.defining.iter().any(|d| d == name) {
                return Err(LoadError::CyclicUse {
                    name: name.to_string(),
                    line,
                });
            }
            return self
                .defs
                .get(name)
                .cloned()
                .ok_or_else(|| LoadError::UndefinedUse {
                    name: name.to_string(),
                    line,
                });
        }
        let def = e.attribute("DEF").map(str::to_string);
        let tag = e.tag_name().name();
        let mut kind = tag.to_string();
        let mut fields: Vec<(String, Value)> = Vec::new();
        for a in e.attributes() {
            let n = a.name();
            if matches!(n, "DEF" | "USE" | "containerField") {
                continue;
            }
            if tag == "ProtoInstance" && n == "name" {
                kind = a.value().to_string();
                continue;
            }
            fields.push((n.to_string(), Value::Raw(a.value().to_string())));
        }
        if let Some(d) = &def {
            self.defining.push(d.clone());
        }
        let res = self.children(e, tag, &mut fields, depth);
        if def.is_some() {
            self.defining.pop();
        }
        res?;
        let node = Rc::new(Node::new(kind, def.clone(), line, fields)?);
        if let Some(d) = def {
            self.defs.insert(d, node.clone());
        }
        Ok(node)
    }

    fn children(
        &mut self,
        e: roxmltree::Node,
        tag: &str,
        fields: &mut Vec<(String, Value)>,
        depth: usize,
    ) -> Result<(), LoadError> {
        for c in e.children().filter(roxmltree::Node::is_element) {
            let ctag = c.tag_name().name();
            if skipped(ctag) {
                continue;
            }
            if ctag == "fieldValue" || (ctag == "field" && tag != "ProtoInstance") {
                // A ProtoInstance's fieldValue, or a Script's field.
                let Some(name) = c.attribute("name") else {
                    continue;
                };
                if let Some(v) = c.attribute("value") {
                    fields.push((name.to_string(), Value::Raw(v.to_string())));
                } else {
                    let mut nodes = Vec::new();
                    for n in c.children().filter(roxmltree::Node::is_element) {
                        if !skipped(n.tag_name().name()) {
                            nodes.push(self.element(n, depth + 1)?);
                        }
                    }
                    fields.push((name.to_string(), Value::Nodes(nodes)));
                }
                continue;
            }
            let container = c.attribute("containerField").unwrap_or("children");
            let child = self.element(c, depth + 1)?;
            push_child(fields, container, child);
        }
        Ok(())
    }
}

fn xml_error(e: &roxmltree::Error) -> LoadError {
    let pos = e.pos();
    match e {
        roxmltree::Error::UnexpectedEndOfStream => LoadError::Truncated {
            line: pos.row,
            open: "an XML element".into(),
        },
        _ => {
            let msg = e.to_string();
            if msg.contains("unexpected end of stream")
                || msg.contains("not closed")
                || msg.contains("never closed")
            {
                LoadError::Truncated {
                    line: pos.row,
                    open: format!("an XML element ({msg})"),
                }
            } else {
                LoadError::Xml {
                    line: pos.row,
                    message: msg,
                }
            }
        }
    }
}

/// Parses X3D XML text.
pub fn parse(text: &str) -> Result<Scene, LoadError> {
    let opts = roxmltree::ParsingOptions {
        allow_dtd: true,
        ..roxmltree::ParsingOptions::default()
    };
    let doc = roxmltree::Document::parse_with_options(text, opts).map_err(|e| xml_error(&e))?;
    let root = doc.root_element();
    let mut r = Reader {
        doc: &doc,
        defs: HashMap::new(),
        defining: Vec::new(),
    };
    // <X3D><head/><Scene>…</Scene></X3D>; a bare <Scene> or fragment reads too.
    let scene_el = if root.tag_name().name() == "X3D" {
        root.children()
            .find(|c| c.is_element() && c.tag_name().name() == "Scene")
    } else {
        Some(root)
    };
    let mut roots = Vec::new();
    if let Some(s) = scene_el {
        for c in s.children().filter(roxmltree::Node::is_element) {
            if !skipped(c.tag_name().name()) {
                roots.push(r.element(c, 1)?);
            }
        }
    }
    Ok(Scene {
        roots,
        protos: Protos::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn containers_def_use_and_errors() {
        let s = parse(
            "<X3D><Scene><HAnimHumanoid DEF='H' name='h'>\
             <HAnimJoint DEF='r' name='humanoid_root' center='0 1 0' containerField='skeleton'/>\
             <HAnimJoint USE='r' containerField='joints'/></HAnimHumanoid></Scene></X3D>",
        )
        .unwrap();
        let h = &s.roots[0];
        let p = Protos::default();
        assert_eq!(h.nodes(&p, "skeleton").len(), 1);
        assert!(Rc::ptr_eq(
            &h.nodes(&p, "skeleton")[0],
            &h.nodes(&p, "joints")[0]
        ));
        assert_eq!(h.string(&p, "name").as_deref(), Some("h"));
        let e =
            parse("<X3D><Scene><Group DEF='g'><Group USE='g'/></Group></Scene></X3D>").unwrap_err();
        assert!(matches!(e, LoadError::CyclicUse { .. }), "{e}");
        let e = parse("<X3D><Scene><Group>\n<Group>").unwrap_err();
        assert!(matches!(e, LoadError::Truncated { .. }), "{e}");
        let e = parse("<X3D><Scene><Group></Transform></Scene></X3D>").unwrap_err();
        assert!(matches!(e, LoadError::Xml { line: 1, .. }), "{e}");
        let deep = format!("{}{}", "<Group>".repeat(300), "</Group>".repeat(300));
        let e = parse(&format!("<X3D><Scene>{deep}</Scene></X3D>")).unwrap_err();
        assert!(matches!(e, LoadError::TooDeep { .. }), "{e}");
    }

    #[test]
    fn proto_instances_read_as_nodes() {
        let s = parse(
            "<X3D><Scene><ProtoInstance name='Joint' DEF='j'>\
             <fieldValue name='center' value='1 2 3'/>\
             <fieldValue name='children'><Group/></fieldValue></ProtoInstance></Scene></X3D>",
        )
        .unwrap();
        let j = &s.roots[0];
        assert_eq!(j.kind, "Joint");
        let p = Protos::default();
        assert_eq!(
            j.vec3(&p, "center").unwrap(),
            Some(glam::Vec3::new(1.0, 2.0, 3.0))
        );
        assert_eq!(j.nodes(&p, "children").len(), 1);
    }
}
