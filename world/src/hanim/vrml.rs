//! A small VRML97 reader (ISO/IEC 14772-1 classic syntax) for what H-Anim
//! files use: nodes and fields, DEF/USE, PROTO and EXTERNPROTO declarations
//! (their field defaults are kept; their bodies are parsed and set aside),
//! IS, ROUTE, Script interfaces, comments, and the X3D classic encoding's
//! PROFILE / COMPONENT / META / UNIT / IMPORT / EXPORT statements.
//!
//! Fields are read untyped — a run of numbers, one string, booleans, a node,
//! or a bracketed list of one of those — so a file may use fields its PROTO
//! never declared (dilbert's Humanoid has a `transalation`). DEF names may be
//! redefined (USE takes the latest, as the spec says); a USE of a node still
//! being defined is a cycle and an error.

use std::collections::HashMap;
use std::rc::Rc;

use super::LoadError;
use super::scene::{Node, NodeRef, Protos, Scene, Value};

/// Deepest nesting of nodes and lists accepted.
pub const MAX_DEPTH: usize = 200;

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Id(String),
    Num(f64),
    Str(String),
    Open,     // {
    Close,    // }
    LBracket, // [
    RBracket, // ]
    Dot,
    Eof,
}

struct Lexer<'a> {
    src: &'a [u8],
    pos: usize,
    line: u32,
}

fn is_id_char(b: u8) -> bool {
    !(b <= 0x20
        || matches!(
            b,
            b'"' | b'#' | b'\'' | b',' | b'.' | b'[' | b'\\' | b']' | b'{' | b'}' | 0x7f
        ))
}

impl<'a> Lexer<'a> {
    fn skip_space(&mut self) {
        while let Some(&b) = self.src.get(self.pos) {
            match b {
                b'\n' => {
                    self.line += 1;
                    self.pos += 1;
                }
                b' ' | b'\t' | b'\r' | b',' => self.pos += 1,
                b'#' => {
                    while let Some(&c) = self.src.get(self.pos) {
                        if c == b'\n' {
                            break;
                        }
                        self.pos += 1;
                    }
                }
                _ => break,
            }
        }
    }

    /// The next token and the line it starts on.
    fn next(&mut self) -> Result<(Tok, u32), LoadError> {
        self.skip_space();
        let line = self.line;
        let Some(&b) = self.src.get(self.pos) else {
            return Ok((Tok::Eof, line));
        };
        let start = self.pos;
        let tok = match b {
            b'{' => {
                self.pos += 1;
                Tok::Open
            }
            b'}' => {
                self.pos += 1;
                Tok::Close
            }
            b'[' => {
                self.pos += 1;
                Tok::LBracket
            }
            b']' => {
                self.pos += 1;
                Tok::RBracket
            }
            b'"' => {
                self.pos += 1;
                let mut out = Vec::new();
                loop {
                    match self.src.get(self.pos) {
                        None => {
                            return Err(LoadError::Truncated {
                                line: self.line,
                                open: format!("a string opened at line {line}"),
                            });
                        }
                        Some(b'"') => {
                            self.pos += 1;
                            break;
                        }
                        Some(b'\\') => {
                            if let Some(&c) = self.src.get(self.pos + 1) {
                                if c == b'\n' {
                                    self.line += 1;
                                }
                                out.push(c);
                            }
                            self.pos += 2;
                        }
                        Some(&c) => {
                            if c == b'\n' {
                                self.line += 1;
                            }
                            out.push(c);
                            self.pos += 1;
                        }
                    }
                }
                Tok::Str(String::from_utf8_lossy(&out).into_owned())
            }
            b'0'..=b'9' | b'+' | b'-' => self.number(line)?,
            b'.' => {
                if self.src.get(self.pos + 1).is_some_and(u8::is_ascii_digit) {
                    self.number(line)?
                } else {
                    self.pos += 1;
                    Tok::Dot
                }
            }
            _ if is_id_char(b) => {
                while self.src.get(self.pos).is_some_and(|&c| is_id_char(c)) {
                    self.pos += 1;
                }
                Tok::Id(String::from_utf8_lossy(&self.src[start..self.pos]).into_owned())
            }
            _ => {
                return Err(LoadError::Syntax {
                    line,
                    message: format!("unexpected character {:?}", char::from(b)),
                });
            }
        };
        Ok((tok, line))
    }

    fn number(&mut self, line: u32) -> Result<Tok, LoadError> {
        let start = self.pos;
        while self
            .src
            .get(self.pos)
            .is_some_and(|&c| c.is_ascii_alphanumeric() || matches!(c, b'.' | b'+' | b'-'))
        {
            self.pos += 1;
        }
        let text = String::from_utf8_lossy(&self.src[start..self.pos]);
        let hex = text
            .strip_prefix("0x")
            .or_else(|| text.strip_prefix("0X"))
            .and_then(|h| u64::from_str_radix(h, 16).ok());
        match hex.map(|h| h as f64).or_else(|| text.parse::<f64>().ok()) {
            Some(x) => Ok(Tok::Num(x)),
            None => Err(LoadError::Syntax {
                line,
                message: format!("{text:?} is not a number"),
            }),
        }
    }
}

struct Parser<'a> {
    lex: Lexer<'a>,
    peeked: Option<(Tok, u32)>,
    /// DEF names per namespace (the file, then each PROTO body).
    defs: Vec<HashMap<String, NodeRef>>,
    /// DEF names whose node is still being read.
    defining: Vec<String>,
    depth: usize,
    protos: Protos,
}

fn describe(t: &Tok) -> String {
    match t {
        Tok::Id(s) => format!("{s:?}"),
        Tok::Num(x) => format!("number {x}"),
        Tok::Str(_) => "a string".into(),
        Tok::Open => "'{'".into(),
        Tok::Close => "'}'".into(),
        Tok::LBracket => "'['".into(),
        Tok::RBracket => "']'".into(),
        Tok::Dot => "'.'".into(),
        Tok::Eof => "the end of the file".into(),
    }
}

impl<'a> Parser<'a> {
    fn peek(&mut self) -> Result<&(Tok, u32), LoadError> {
        if self.peeked.is_none() {
            self.peeked = Some(self.lex.next()?);
        }
        Ok(self.peeked.as_ref().expect("just filled"))
    }

    fn bump(&mut self) -> Result<(Tok, u32), LoadError> {
        match self.peeked.take() {
            Some(t) => Ok(t),
            None => self.lex.next(),
        }
    }

    fn unexpected(&self, t: &Tok, line: u32, wanted: &str, inside: &str) -> LoadError {
        if *t == Tok::Eof {
            LoadError::Truncated {
                line,
                open: inside.to_string(),
            }
        } else {
            LoadError::Syntax {
                line,
                message: format!("expected {wanted}, found {}", describe(t)),
            }
        }
    }

    fn id(&mut self, wanted: &str, inside: &str) -> Result<(String, u32), LoadError> {
        match self.bump()? {
            (Tok::Id(s), l) => Ok((s, l)),
            (t, l) => Err(self.unexpected(&t, l, wanted, inside)),
        }
    }

    fn expect(&mut self, want: Tok, inside: &str) -> Result<u32, LoadError> {
        let (t, l) = self.bump()?;
        if t == want {
            Ok(l)
        } else {
            Err(self.unexpected(&t, l, &describe(&want), inside))
        }
    }

    fn enter(&mut self, line: u32) -> Result<(), LoadError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(LoadError::TooDeep {
                line,
                limit: MAX_DEPTH,
            });
        }
        Ok(())
    }

    /// Statements until `end` (Eof for the file, `}` for a PROTO body).
    fn statements(&mut self, end: Tok, inside: &str) -> Result<Vec<NodeRef>, LoadError> {
        let mut out = Vec::new();
        loop {
            let (t, l) = self.peek()?.clone();
            if t == end {
                self.bump()?;
                return Ok(out);
            }
            match t {
                Tok::Eof => return Err(self.unexpected(&t, l, "a node", inside)),
                Tok::Id(ref s) if self.statement_keyword(s)? => {}
                Tok::Id(_) => out.push(self.node_statement(inside)?),
                other => {
                    return Err(LoadError::Syntax {
                        line: l,
                        message: format!("expected a node, found {}", describe(&other)),
                    });
                }
            }
        }
    }

    /// Handles PROTO, EXTERNPROTO, ROUTE and the X3D classic header
    /// statements; false when `s` is none of them.
    fn statement_keyword(&mut self, s: &str) -> Result<bool, LoadError> {
        match s {
            "PROTO" => self.proto()?,
            "EXTERNPROTO" => self.externproto()?,
            "ROUTE" => {
                self.bump()?;
                let inside = "a ROUTE";
                self.id("a node name", inside)?;
                self.expect(Tok::Dot, inside)?;
                self.id("an event name", inside)?;
                let (to, l) = self.id("TO", inside)?;
                if to != "TO" {
                    return Err(LoadError::Syntax {
                        line: l,
                        message: format!("expected TO in a ROUTE, found {to:?}"),
                    });
                }
                self.id("a node name", inside)?;
                self.expect(Tok::Dot, inside)?;
                self.id("an event name", inside)?;
            }
            "PROFILE" | "COMPONENT" => {
                self.bump()?;
                self.id("a name", s)?;
            }
            "META" => {
                self.bump()?;
                for _ in 0..2 {
                    if let (t, l) = self.bump()?
                        && !matches!(t, Tok::Str(_))
                    {
                        return Err(self.unexpected(&t, l, "a string", "a META statement"));
                    }
                }
            }
            "UNIT" => {
                self.bump()?;
                self.id("a unit category", s)?;
                self.id("a unit name", s)?;
                let (t, l) = self.bump()?;
                if !matches!(t, Tok::Num(_)) {
                    return Err(self.unexpected(&t, l, "a number", "a UNIT statement"));
                }
            }
            "IMPORT" | "EXPORT" => {
                self.bump()?;
                self.id("a name", s)?;
                if matches!(self.peek()?, (Tok::Dot, _)) {
                    self.bump()?;
                    self.id("a name", s)?;
                }
                if matches!(self.peek()?, (Tok::Id(a), _) if a == "AS") {
                    self.bump()?;
                    self.id("a name", s)?;
                }
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    fn interface(
        &mut self,
        name: &str,
        with_values: bool,
    ) -> Result<Vec<(String, Value)>, LoadError> {
        let inside = format!("the interface of PROTO {name}");
        self.expect(Tok::LBracket, &inside)?;
        let mut defaults = Vec::new();
        loop {
            let (t, l) = self.bump()?;
            let kw = match t {
                Tok::RBracket => return Ok(defaults),
                Tok::Id(s) => s,
                t => return Err(self.unexpected(&t, l, "a field declaration", &inside)),
            };
            let has_value = match kw.as_str() {
                "field" | "exposedField" | "initializeOnly" | "inputOutput" => with_values,
                "eventIn" | "eventOut" | "inputOnly" | "outputOnly" => false,
                other => {
                    return Err(LoadError::Syntax {
                        line: l,
                        message: format!(
                            "expected a field declaration in PROTO {name}, found {other:?}"
                        ),
                    });
                }
            };
            self.id("a field type", &inside)?;
            let (field, _) = self.id("a field name", &inside)?;
            if has_value {
                let v = self.value(&field, &inside)?;
                defaults.push((field, v));
            }
        }
    }

    fn proto(&mut self) -> Result<(), LoadError> {
        let (_, line) = self.bump()?;
        let (name, _) = self.id("a PROTO name", "a PROTO declaration")?;
        self.enter(line)?;
        let defaults = self.interface(&name, true)?;
        self.expect(Tok::Open, &format!("PROTO {name}"))?;
        // The body has its own DEF namespace.
        self.defs.push(HashMap::new());
        let outer = std::mem::take(&mut self.defining);
        let body = self.statements(
            Tok::Close,
            &format!("the body of PROTO {name} (line {line})"),
        );
        self.defining = outer;
        self.defs.pop();
        body?;
        self.depth -= 1;
        self.protos.defaults.insert(name, defaults);
        Ok(())
    }

    fn externproto(&mut self) -> Result<(), LoadError> {
        let (_, line) = self.bump()?;
        let (name, _) = self.id("an EXTERNPROTO name", "an EXTERNPROTO declaration")?;
        self.interface(&name, false)?;
        let inside = format!("EXTERNPROTO {name} (line {line})");
        match self.bump()? {
            (Tok::Str(_), _) => {}
            (Tok::LBracket, _) => loop {
                match self.bump()? {
                    (Tok::RBracket, _) => break,
                    (Tok::Str(_), _) => {}
                    (t, l) => return Err(self.unexpected(&t, l, "a URL string", &inside)),
                }
            },
            (t, l) => return Err(self.unexpected(&t, l, "a URL", &inside)),
        }
        // Without its file we know no defaults: the H-Anim ones apply.
        self.protos.defaults.entry(name).or_default();
        Ok(())
    }

    /// `DEF name node`, `USE name` or `node`.
    fn node_statement(&mut self, inside: &str) -> Result<NodeRef, LoadError> {
        let (first, line) = self.id("a node", inside)?;
        match first.as_str() {
            "USE" => {
                let (name, l) = self.id("a DEF name", inside)?;
                if self.defining.contains(&name) {
                    return Err(LoadError::CyclicUse { name, line: l });
                }
                self.defs
                    .last()
                    .and_then(|d| d.get(&name))
                    .cloned()
                    .ok_or(LoadError::UndefinedUse { name, line: l })
            }
            "DEF" => {
                let (name, _) = self.id("a DEF name", inside)?;
                let (kind, kl) = self.id("a node type", inside)?;
                self.defining.push(name.clone());
                let node = self.node_body(kind, Some(name.clone()), kl);
                self.defining.pop();
                let node = node?;
                if let Some(d) = self.defs.last_mut() {
                    d.insert(name, node.clone());
                }
                Ok(node)
            }
            _ => self.node_body(first, None, line),
        }
    }

    fn node_body(
        &mut self,
        kind: String,
        def: Option<String>,
        line: u32,
    ) -> Result<NodeRef, LoadError> {
        let inside = match &def {
            Some(d) => format!("DEF {d} {kind} (line {line})"),
            None => format!("{kind} (line {line})"),
        };
        self.expect(Tok::Open, &inside)?;
        self.enter(line)?;
        let mut fields = Vec::new();
        loop {
            // PROTO and ROUTE may appear among a node's fields.
            if let (Tok::Id(s), _) = self.peek()?.clone()
                && matches!(s.as_str(), "PROTO" | "EXTERNPROTO" | "ROUTE")
            {
                self.statement_keyword(&s)?;
                continue;
            }
            let (t, l) = self.bump()?;
            let name = match t {
                Tok::Close => break,
                Tok::Id(s) => s,
                t => return Err(self.unexpected(&t, l, "a field name", &inside)),
            };
            match name.as_str() {
                // A Script's (or X3D prototype's) own interface.
                "field" | "exposedField" | "eventIn" | "eventOut" | "initializeOnly"
                | "inputOutput" | "inputOnly" | "outputOnly" => {
                    self.id("a field type", &inside)?;
                    let (field, _) = self.id("a field name", &inside)?;
                    let takes_value = matches!(
                        name.as_str(),
                        "field" | "exposedField" | "initializeOnly" | "inputOutput"
                    );
                    let is_is = matches!(self.peek()?, (Tok::Id(s), _) if s == "IS");
                    if takes_value || is_is {
                        let v = self.value(&field, &inside)?;
                        fields.push((field, v));
                    }
                }
                _ => {
                    let v = self.value(&name, &inside)?;
                    fields.push((name, v));
                }
            }
        }
        self.depth -= 1;
        Ok(Rc::new(Node::new(kind, def, line, fields)?))
    }

    fn value(&mut self, field: &str, inside: &str) -> Result<Value, LoadError> {
        let (t, line) = self.peek()?.clone();
        match t {
            Tok::Num(_) => {
                let mut v = Vec::new();
                while let (Tok::Num(x), _) = self.peek()? {
                    v.push(*x);
                    self.bump()?;
                }
                Ok(Value::Nums(v))
            }
            Tok::Str(s) => {
                self.bump()?;
                Ok(Value::Strs(vec![s]))
            }
            Tok::LBracket => {
                self.bump()?;
                self.enter(line)?;
                let v = self.list(field, line, inside)?;
                self.depth -= 1;
                Ok(v)
            }
            Tok::Id(s) => match s.as_str() {
                "TRUE" | "FALSE" => {
                    self.bump()?;
                    Ok(Value::Bools(vec![s == "TRUE"]))
                }
                "NULL" => {
                    self.bump()?;
                    Ok(Value::Nodes(Vec::new()))
                }
                "IS" => {
                    self.bump()?;
                    let (n, _) = self.id("a PROTO field name", inside)?;
                    Ok(Value::Is(n))
                }
                _ => Ok(Value::Nodes(vec![self.node_statement(inside)?])),
            },
            other => {
                Err(self.unexpected(&other, line, &format!("a value for field {field}"), inside))
            }
        }
    }

    fn list(&mut self, field: &str, line: u32, inside: &str) -> Result<Value, LoadError> {
        let inside = format!("the list of field {field} opened at line {line} in {inside}");
        let mut nums = Vec::new();
        let mut strs = Vec::new();
        let mut bools = Vec::new();
        let mut nodes = Vec::new();
        loop {
            let (t, l) = self.peek()?.clone();
            match t {
                Tok::RBracket => {
                    self.bump()?;
                    break;
                }
                Tok::Num(x) => {
                    self.bump()?;
                    nums.push(x);
                }
                Tok::Str(s) => {
                    self.bump()?;
                    strs.push(s);
                }
                Tok::Id(ref s) if s == "TRUE" || s == "FALSE" => {
                    self.bump()?;
                    bools.push(s == "TRUE");
                }
                Tok::Id(ref s) if s == "NULL" => {
                    self.bump()?;
                }
                Tok::Id(_) => nodes.push(self.node_statement(&inside)?),
                other => return Err(self.unexpected(&other, l, "a list item or ']'", &inside)),
            }
        }
        let kinds = [
            !nums.is_empty(),
            !strs.is_empty(),
            !bools.is_empty(),
            !nodes.is_empty(),
        ]
        .iter()
        .filter(|x| **x)
        .count();
        if kinds > 1 {
            return Err(LoadError::Syntax {
                line,
                message: format!(
                    "the list of field {field} mixes numbers, strings, booleans and nodes"
                ),
            });
        }
        Ok(if !nums.is_empty() {
            Value::Nums(nums)
        } else if !strs.is_empty() {
            Value::Strs(strs)
        } else if !bools.is_empty() {
            Value::Bools(bools)
        } else if !nodes.is_empty() {
            Value::Nodes(nodes)
        } else {
            Value::Empty
        })
    }
}

/// Parses VRML97 (or X3D classic) text, header line included.
pub fn parse(text: &str) -> Result<Scene, LoadError> {
    let mut p = Parser {
        lex: Lexer {
            src: text.as_bytes(),
            pos: 0,
            line: 1,
        },
        peeked: None,
        defs: vec![HashMap::new()],
        defining: Vec::new(),
        depth: 0,
        protos: Protos::default(),
    };
    let roots = p.statements(Tok::Eof, "the file")?;
    Ok(Scene {
        roots,
        protos: p.protos,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_protos_def_use_and_is() {
        let s = parse(
            "#VRML V2.0 utf8\n\
             PROTO Joint [ exposedField SFVec3f center 0 0 0 exposedField MFNode children [ ]\n\
               exposedField SFString name \"\" eventIn MFNode addChildren ]\n\
             { Transform { center IS center children IS children } }\n\
             EXTERNPROTO Site [ exposedField SFString name ] [ \"site.wrl#Site\" \"x\" ]\n\
             DEF a Joint { name \"x\" center 1, 2, 3 # comment\n children [ DEF b Joint {} USE b ] }\n\
             ROUTE a.center_changed TO b.set_center\n",
        )
        .unwrap();
        assert_eq!(s.roots.len(), 1);
        let a = &s.roots[0];
        assert_eq!(a.def.as_deref(), Some("a"));
        assert_eq!(
            a.vec3(&s.protos, "center").unwrap(),
            Some(glam::Vec3::new(1.0, 2.0, 3.0))
        );
        let kids = a.nodes(&s.protos, "children");
        assert_eq!(kids.len(), 2);
        assert!(Rc::ptr_eq(&kids[0], &kids[1]));
        assert!(kids[0].is_empty());
        // The PROTO's default stands in for a missing field.
        assert_eq!(
            kids[0].vec3(&s.protos, "center").unwrap(),
            Some(glam::Vec3::ZERO)
        );
        assert!(s.protos.defaults.contains_key("Site"));
    }

    #[test]
    fn cycles_truncation_and_depth_are_errors() {
        let e = parse("#VRML V2.0 utf8\nDEF a Group { children [ USE a ] }").unwrap_err();
        assert!(
            matches!(e, LoadError::CyclicUse { ref name, line: 2 } if name == "a"),
            "{e}"
        );
        let e = parse("#VRML V2.0 utf8\nGroup { children [ USE nope ] }").unwrap_err();
        assert!(matches!(e, LoadError::UndefinedUse { .. }), "{e}");
        let e = parse("#VRML V2.0 utf8\nGroup {\n children [\n Joint { center 1 2").unwrap_err();
        assert!(matches!(e, LoadError::Truncated { line: 4, .. }), "{e}");
        let e = parse("#VRML V2.0 utf8\nWorldInfo { title \"never closed }").unwrap_err();
        assert!(matches!(e, LoadError::Truncated { .. }), "{e}");
        let deep = "Group { children [ ".repeat(150);
        let e = parse(&deep).unwrap_err();
        assert!(matches!(e, LoadError::TooDeep { .. }), "{e}");
        let e = parse("Group { children 1.2.3 }").unwrap_err();
        assert!(matches!(e, LoadError::Syntax { line: 1, .. }), "{e}");
    }

    #[test]
    fn use_cannot_build_a_graph_deeper_than_the_limit() {
        // Each DEF nests the previous one 90 deep: shallow text, a deep graph.
        let mut text = String::from("#VRML V2.0 utf8\nDEF d0 Group {}\n");
        for i in 1..20 {
            text += &format!(
                "DEF d{i} {} USE d{} {}\n",
                "Group { children [ ".repeat(90),
                i - 1,
                "] } ".repeat(90)
            );
        }
        let e = parse(&text).unwrap_err();
        assert!(matches!(e, LoadError::TooDeep { limit: 1000, .. }), "{e}");
    }

    #[test]
    fn script_interfaces_and_x3d_classic_headers() {
        let s = parse(
            "#X3D V3.0 utf8\nPROFILE Immersive\nCOMPONENT H-Anim:1\nMETA \"a\" \"b\"\n\
             Script { field SFNode n USE x eventIn SFTime t url \"javascript: f()\" }",
        );
        assert!(matches!(s, Err(LoadError::UndefinedUse { .. })));
        let s = parse(
            "#X3D V3.0 utf8\nPROFILE Immersive\nCOMPONENT H-Anim:1\nDEF x Group {}\n\
             Script { field SFNode n USE x eventIn SFTime t url \"javascript: f()\" }",
        )
        .unwrap();
        assert_eq!(s.roots.len(), 2);
    }
}
