//! The viewer page's files, embedded: `index.html` and its ES modules
//! (`src/web`), the three.js release it draws with (`src/web/vendor/three`,
//! served under `/vendor/three/`), served as they are, and `/protocol.js`, written at start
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
pub const MODULES: [(&str, &str); 8] = [
    ("/app.js", include_str!("../../../src/web/app.js")),
    ("/bodies.js", include_str!("../../../src/web/bodies.js")),
    ("/labels.js", include_str!("../../../src/web/labels.js")),
    ("/meeting.js", include_str!("../../../src/web/meeting.js")),
    ("/net.js", include_str!("../../../src/web/net.js")),
    ("/room.js", include_str!("../../../src/web/room.js")),
    ("/view.js", include_str!("../../../src/web/view.js")),
    ("/voice.js", include_str!("../../../src/web/voice.js")),
];

/// three.js (`src/web/vendor/three`: its README names the release), by the
/// path each file is served at; the page's import map names `three` and
/// `three/addons/` after them.
pub const VENDOR: [(&str, &str); 5] = [
    (
        "/vendor/three/build/three.module.js",
        include_str!("../../../src/web/vendor/three/build/three.module.js"),
    ),
    (
        "/vendor/three/build/three.core.js",
        include_str!("../../../src/web/vendor/three/build/three.core.js"),
    ),
    (
        "/vendor/three/examples/jsm/loaders/GLTFLoader.js",
        include_str!("../../../src/web/vendor/three/examples/jsm/loaders/GLTFLoader.js"),
    ),
    (
        "/vendor/three/examples/jsm/utils/SkeletonUtils.js",
        include_str!("../../../src/web/vendor/three/examples/jsm/utils/SkeletonUtils.js"),
    ),
    (
        "/vendor/three/examples/jsm/utils/BufferGeometryUtils.js",
        include_str!("../../../src/web/vendor/three/examples/jsm/utils/BufferGeometryUtils.js"),
    ),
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
    for (path, body) in MODULES.into_iter().chain(VENDOR) {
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
    fn three_js_is_served_whole_with_its_own_imports() {
        for (path, body) in VENDOR {
            assert!(body.len() > 1000, "{path} is {} bytes", body.len());
            // Every relative import of a vendored file is served too.
            for line in body
                .lines()
                .filter(|l| l.starts_with("import ") || l.starts_with("} from "))
            {
                let Some(at) = line.find("from '") else {
                    continue;
                };
                let from = &line[at + 6..line.rfind('\'').unwrap()];
                if from == "three" {
                    continue;
                }
                let dir = &path[..path.rfind('/').unwrap()];
                let mut parts: Vec<&str> = dir.split('/').collect();
                for seg in from.split('/') {
                    match seg {
                        "." => {}
                        ".." => {
                            parts.pop();
                        }
                        s => parts.push(s),
                    }
                }
                let target = parts.join("/");
                assert!(
                    VENDOR.iter().any(|(p, _)| *p == target),
                    "{path} imports {from} ({target}), which is not served"
                );
            }
        }
        assert!(VENDOR[0].1.contains("three.core.js"));
        assert!(VENDOR[1].1.contains("const REVISION = '187';"));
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
        assert!(js.contains("export const RECONNECT = [1006, 4000, 4002, 4003, 4004];\n"));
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
        let served: Vec<&str> = MODULES.iter().chain(&VENDOR).map(|(p, _)| *p).collect();
        // Named relative to the page, so that it works under a path prefix
        // (a reverse proxy's `/prefix/`).
        assert!(INDEX.contains(r#"<script type="module" src="app.js"></script>"#));
        for (path, module) in MODULES {
            assert!(
                !module.contains("fetch('/")
                    && !module.contains("from '/")
                    && !module.contains("(`/"),
                "{path} names a path from the host's root"
            );
        }
        // The import map: three.js's bare specifiers, onto what is served
        // (relative to the page too).
        let three = "vendor/three/build/three.module.js";
        let addons = "vendor/three/examples/jsm/";
        assert!(INDEX.contains(&format!(r#""three": "./{three}""#)));
        assert!(INDEX.contains(&format!(r#""three/addons/": "./{addons}""#)));
        let js = protocol_js();
        for (path, module) in MODULES {
            assert!(!module.contains("{{"), "{path}: a placeholder left");
            for line in module.lines().filter(|l| l.starts_with("import ")) {
                let end = line.rfind('\'').unwrap();
                let from = &line[line[..end].rfind('\'').unwrap() + 1..end];
                let from = if from == "three" {
                    format!("/{three}")
                } else if let Some(rest) = from.strip_prefix("three/addons/") {
                    format!("/{addons}{rest}")
                } else {
                    from.trim_start_matches('.').to_string()
                };
                assert!(
                    served.contains(&from.as_str()) || from == PROTOCOL_PATH,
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
