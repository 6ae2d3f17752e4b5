//! The viewer page's files, embedded: `index.html` and its ES modules
//! (`src/web`), served as they are, and `/protocol.js`, written at start
//! from the Rust constants the page must agree with (the protocol version,
//! the voice clock's, [`net::close`], the joint table of
//! [`world::body::Part`]), so the page copies none of them by hand.
//! `host` serves `/` and mounts [`routes`]; this module knows no zone.

use axum::Router;
use axum::body::Bytes;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use world::body::Part;

/// The page served at `/`.
pub const INDEX: &str = include_str!("../../../src/web/index.html");

/// The page's modules as they are stored, by the path each is served at.
pub const MODULES: [(&str, &str); 5] = [
    ("/app.js", include_str!("../../../src/web/app.js")),
    ("/meeting.js", include_str!("../../../src/web/meeting.js")),
    ("/net.js", include_str!("../../../src/web/net.js")),
    ("/view.js", include_str!("../../../src/web/view.js")),
    ("/voice.js", include_str!("../../../src/web/voice.js")),
];

/// Where [`protocol_js`] is served.
pub const PROTOCOL_PATH: &str = "/protocol.js";

/// The media type of every module (RFC 9239).
pub const JAVASCRIPT: &str = "text/javascript; charset=utf-8";

/// The page's `/protocol.js`: this build's protocol constants as an ES
/// module.
#[must_use]
pub fn protocol_js() -> String {
    let close: Vec<String> = net::close::ALL
        .iter()
        .map(|c| format!("{}: {}", c.name, c.code))
        .collect();
    let reconnect: Vec<String> = net::close::ALL
        .iter()
        .filter(|c| c.reconnect)
        .map(|c| c.code.to_string())
        .collect();
    let joints = serde_json::to_string(&Part::ALL).unwrap_or_default();
    let parents: Vec<String> = Part::ALL
        .iter()
        .map(|p| {
            p.canonical_parent()
                .and_then(|q| Part::ALL.iter().position(|r| *r == q))
                .map_or_else(|| "-1".to_string(), |i| i.to_string())
        })
        .collect();
    format!(
        "// Written by the host (actors::page) from its Rust constants.\n\
         export const PROTOCOL = {};\n\
         // audio::clock: the margin a frame should land before the mixer's\n\
         // tick, and how far off the send clock may be before it moves.\n\
         export const VOICE_MARGIN_US = {};\n\
         export const VOICE_REALIGN_US = {};\n\
         // net::close: the close codes, and those worth reconnecting on.\n\
         export const CLOSE = {{ {} }};\n\
         export const RECONNECT = [{}];\n\
         // world::body::Part::ALL: the joints of a pose frame, and each one's\n\
         // parent (an index; -1 for the root).\n\
         export const JOINTS = {};\n\
         export const PARENT = [{}];\n",
        net::PROTOCOL_VERSION,
        audio::clock::MARGIN_US,
        audio::clock::REALIGN_US,
        close.join(", "),
        reconnect.join(", "),
        joints,
        parents.join(", "),
    )
}

/// The modules' routes (none unless `page`: a host without the viewer
/// serves none of its parts), each answered with [`JAVASCRIPT`].
pub fn routes<S: Clone + Send + Sync + 'static>(page: bool) -> Router<S> {
    let mut router = Router::new();
    if !page {
        return router;
    }
    let protocol = Bytes::from(protocol_js());
    router = router.route(
        PROTOCOL_PATH,
        get(move || std::future::ready(script(protocol.clone()))),
    );
    for (path, body) in MODULES {
        router = router.route(path, get(move || std::future::ready(script(body))));
    }
    router
}

fn script(body: impl Into<Bytes>) -> Response {
    ([(header::CONTENT_TYPE, JAVASCRIPT)], body.into()).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The names a module imports from `from` (`import { A, B } from 'from'`).
    fn imports<'a>(module: &'a str, from: &str) -> Vec<&'a str> {
        module
            .lines()
            .filter(|l| l.starts_with("import {") && l.contains(&format!("'{from}'")))
            .flat_map(|l| l["import {".len()..l.find('}').unwrap()].split(','))
            .map(str::trim)
            .collect()
    }

    #[test]
    fn the_protocol_module_is_this_builds() {
        let js = protocol_js();
        assert!(js.contains(&format!(
            "export const PROTOCOL = {};\n",
            net::PROTOCOL_VERSION
        )));
        assert!(js.contains(&format!("VOICE_MARGIN_US = {};\n", audio::clock::MARGIN_US)));
        assert!(js.contains(&format!(
            "VOICE_REALIGN_US = {};\n",
            audio::clock::REALIGN_US
        )));
        for c in net::close::ALL {
            assert!(js.contains(&format!("{}: {}", c.name, c.code)), "{c:?}");
        }
        assert!(js.contains("export const RECONNECT = [1006, 4000, 4002];\n"));
        // The skeleton the page draws: each joint's parent from world.
        assert!(js.contains("export const PARENT = [-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 2, 13, 14, 15, 2, 17, 18, 19];\n"));
        assert!(js.contains(r#"export const JOINTS = ["pelvis","lower_back","#));
        for (i, p) in Part::ALL.iter().enumerate() {
            let parent = p
                .canonical_parent()
                .map(|q| Part::ALL.iter().position(|r| *r == q));
            assert!(
                parent.is_none_or(|k| k < Some(i)),
                "{p:?} before its parent"
            );
        }
    }

    #[test]
    fn every_module_the_page_loads_is_served_and_every_constant_it_imports_is_written() {
        let served: Vec<&str> = MODULES.iter().map(|(p, _)| *p).collect();
        assert!(INDEX.contains(r#"<script type="module" src="/app.js"></script>"#));
        let js = protocol_js();
        for (path, module) in MODULES {
            assert!(!module.contains("{{"), "{path}: a placeholder left");
            for line in module.lines().filter(|l| l.starts_with("import ")) {
                let from = &line[line.find("'./").unwrap() + 2..line.rfind('\'').unwrap()];
                let from = from.trim_start_matches('.');
                assert!(
                    served.contains(&from) || from == PROTOCOL_PATH,
                    "{path} imports {from}, which is not served"
                );
            }
            for name in imports(module, "./protocol.js") {
                assert!(
                    js.contains(&format!("export const {name} = ")),
                    "{path} imports {name}, which /protocol.js does not export"
                );
            }
        }
        // The constants come from the host, never from a copy in the page.
        for (path, module) in MODULES {
            assert!(!module.contains("const PARENT"), "{path} copies the joints");
            assert!(!module.contains("=== 4002"), "{path} copies a close code");
        }
    }
}
