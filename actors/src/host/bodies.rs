//! The avatar files the zone accepted, over HTTP: `GET /avatars/HASH` (the
//! file itself) and `GET /avatars/HASH/body.glb` (its body as a skinned
//! glTF binary, `world::hanim::glb`; `default` names the default avatar),
//! each glTF made once and kept in memory by hash. Asks the zone (and, in a
//! cluster, the zone's store) for files; touches nothing else.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::App;
use crate::host::zone::{GetAvatar, Wears};

/// Most bodies kept; beyond, the cache starts again (they are remade on
/// demand in milliseconds).
const MAX_KEPT: usize = 256;

/// The glTF bodies made so far, by avatar hash (`default` for ours).
#[derive(Default)]
pub(super) struct Bodies {
    made: Mutex<HashMap<String, Arc<[u8]>>>,
}

impl Bodies {
    fn get(&self, key: &str) -> Option<Arc<[u8]>> {
        self.made.lock().ok()?.get(key).cloned()
    }

    fn keep(&self, key: &str, glb: Arc<[u8]>) {
        if let Ok(mut m) = self.made.lock() {
            if m.len() >= MAX_KEPT {
                m.clear();
            }
            m.insert(key.to_string(), glb);
        }
    }
}

/// The file the zone (or the cluster's store) holds under `hash`.
async fn find(app: &App, hash: &str) -> Result<Option<Vec<u8>>, actix::MailboxError> {
    let found = app
        .zone
        .send(GetAvatar {
            hash: hash.to_string(),
        })
        .await?;
    if found.is_some() {
        return Ok(found);
    }
    let Some(shared) = &app.avatars else {
        return Ok(None);
    };
    // Waiting for a file still on its way only if a member wears it: a
    // stranger's guess is answered at once.
    let worn = app
        .zone
        .send(Wears {
            hash: hash.to_string(),
        })
        .await
        == Ok(true);
    match shared.get(hash, worn).await {
        Ok(bytes) => Ok(Some(bytes)),
        Err(e) => {
            tracing::debug!(error = %e, "avatar not in the cluster's store");
            Ok(None)
        }
    }
}

fn unavailable(e: &actix::MailboxError) -> Response {
    (
        StatusCode::SERVICE_UNAVAILABLE,
        format!("the zone is not answering: {e}\n"),
    )
        .into_response()
}

/// `GET /avatars/HASH`: an avatar file the zone accepted, by content hash.
pub(super) async fn avatar_file(State(app): State<App>, Path(hash): Path<String>) -> Response {
    if !crate::avatars::is_hash(&hash) {
        return (
            StatusCode::BAD_REQUEST,
            "an avatar is named by the 64 hex digits of its SHA-256\n",
        )
            .into_response();
    }
    match find(&app, &hash).await {
        Ok(Some(bytes)) => (
            [
                (header::CONTENT_TYPE, crate::avatars::media_type(&bytes)),
                (header::CACHE_CONTROL, "public, max-age=31536000, immutable"),
            ],
            bytes,
        )
            .into_response(),
        Ok(None) => (StatusCode::NOT_FOUND, "no avatar with that hash here\n").into_response(),
        Err(e) => unavailable(&e),
    }
}

/// Converts an avatar file to glTF off the async threads.
async fn convert(bytes: Vec<u8>) -> Result<Arc<[u8]>, String> {
    tokio::task::spawn_blocking(move || {
        let avatar = world::hanim::parse(&bytes, "avatar").map_err(|e| e.to_string())?;
        let glb = world::hanim::glb::write(&avatar).map_err(|e| e.to_string())?;
        Ok(Arc::from(glb.bytes))
    })
    .await
    .map_err(|e| format!("the conversion stopped: {e}"))?
}

/// `GET /avatars/HASH/body.glb`: the avatar's body as a skinned glTF
/// binary (`default`: the default avatar's, which members without an
/// avatar of their own wear).
pub(super) async fn body_glb(State(app): State<App>, Path(hash): Path<String>) -> Response {
    let default_hash = || crate::avatars::content_hash(world::hanim::DEFAULT_AVATAR_X3D);
    let key = if hash == "default" || hash == default_hash() {
        "default".to_string()
    } else if crate::avatars::is_hash(&hash) {
        hash
    } else {
        return (
            StatusCode::BAD_REQUEST,
            "a body is named by the 64 lower-case hex digits of its avatar's SHA-256 \
             (/avatars/HASH/body.glb), or default (/avatars/default/body.glb)\n",
        )
            .into_response();
    };
    let glb = match app.bodies.get(&key) {
        Some(g) => g,
        None => {
            let bytes = if key == "default" {
                world::hanim::DEFAULT_AVATAR_X3D.to_vec()
            } else {
                match find(&app, &key).await {
                    Ok(Some(b)) => b,
                    Ok(None) => {
                        return (StatusCode::NOT_FOUND, "no avatar with that hash here\n")
                            .into_response();
                    }
                    Err(e) => return unavailable(&e),
                }
            };
            match convert(bytes).await {
                Ok(g) => {
                    app.bodies.keep(&key, g.clone());
                    g
                }
                Err(e) => {
                    tracing::error!(error = %e, hash = %key, "cannot make an avatar's glTF body");
                    return (
                        StatusCode::INTERNAL_SERVER_ERROR,
                        format!("cannot make this avatar's glTF body: {e}\n"),
                    )
                        .into_response();
                }
            }
        }
    };
    (
        [
            (header::CONTENT_TYPE, "model/gltf-binary"),
            (header::CACHE_CONTROL, "public, max-age=3600"),
        ],
        axum::body::Bytes::from_owner(glb),
    )
        .into_response()
}
