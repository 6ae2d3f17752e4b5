//! Slide images over HTTP: `POST /slides` takes one image from a member
//! who may change the slides, and `GET /slides/HASH` serves a kept one
//! with its content type.
//!
//! An upload names its member by the resume token of the member's welcome
//! (`Authorization: Bearer TOKEN`), is refused before its body is read if
//! that member may not present or its length is over the limit, and is
//! checked off the async threads (`world::objects::picture::check`: kind,
//! size in pixels from the header, then a full decode). It is answered
//! only once the image is stored (in a cluster, in the zone's object store
//! too), with its hash; the deck itself is then an intent over the
//! WebSocket (`Intent::Deck`), applied in the board's version order.
//! Asks the zone; touches nothing else.

use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use world::objects::picture::{self, Format, MAX_IMAGE_BYTES, PictureError};

use super::App;
use crate::host::zone::{GetSlide, KeepSlide, MayUpload};

fn refuse(status: StatusCode, why: impl std::fmt::Display) -> Response {
    (status, format!("refused: {why}\n")).into_response()
}

fn too_many(bytes: usize) -> Response {
    refuse(
        StatusCode::PAYLOAD_TOO_LARGE,
        PictureError::TooManyBytes {
            bytes,
            max: MAX_IMAGE_BYTES,
        },
    )
}

/// Puts the world file's slide images in the zone's object store, so the
/// zone's other hosts serve them too. A failure is logged: this host still
/// serves them from its own store.
pub(super) async fn share(
    shared: &crate::cluster::avatars::Avatars,
    images: &[world::scene::SlideImage],
) {
    for image in images {
        let hash = image.hash.as_str();
        if let Err(e) = shared.put(hash, &image.bytes).await {
            tracing::warn!(error = %e, hash, "cannot share a slide image");
        }
    }
}

/// `POST /slides`: one slide image, answered with
/// `{"hash", "type", "width", "height"}` once it is kept.
pub(super) async fn upload(State(app): State<App>, headers: HeaderMap, body: Body) -> Response {
    let token = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    let Some(token) = token.filter(|t| !t.is_empty()) else {
        return refuse(
            StatusCode::UNAUTHORIZED,
            "an upload carries the resume token of your welcome (Authorization: Bearer TOKEN)",
        );
    };
    let asked = app
        .zone
        .send(MayUpload {
            token: token.to_string(),
        })
        .await;
    let by = match asked {
        Ok(Ok(id)) => id,
        Ok(Err(e)) => return refuse(e.status(), e),
        Err(e) => return refuse(StatusCode::SERVICE_UNAVAILABLE, e),
    };
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<usize>().ok());
    if let Some(n) = declared.filter(|n| *n > MAX_IMAGE_BYTES) {
        return too_many(n);
    }
    let bytes = match axum::body::to_bytes(body, MAX_IMAGE_BYTES + 1).await {
        Ok(b) if b.len() > MAX_IMAGE_BYTES => return too_many(b.len()),
        Ok(b) => b.to_vec(),
        // Over the limit while streaming (no length given), or cut off.
        Err(e) => {
            return refuse(
                StatusCode::PAYLOAD_TOO_LARGE,
                format!("the body could not be read within {MAX_IMAGE_BYTES} bytes (8 MiB): {e}"),
            );
        }
    };
    let checked =
        tokio::task::spawn_blocking(move || picture::check(&bytes).map(|p| (p, bytes))).await;
    let (p, bytes) = match checked {
        Ok(Ok(v)) => v,
        Ok(Err(e @ PictureError::TooManyBytes { .. })) => {
            return refuse(StatusCode::PAYLOAD_TOO_LARGE, e);
        }
        Ok(Err(e)) => return refuse(StatusCode::UNPROCESSABLE_ENTITY, e),
        Err(e) => return refuse(StatusCode::INTERNAL_SERVER_ERROR, e),
    };
    let keep = KeepSlide {
        by,
        hash: p.hash.clone(),
        bytes,
    };
    match app.zone.send(keep).await {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return refuse(e.status(), e),
        Err(e) => return refuse(StatusCode::SERVICE_UNAVAILABLE, e),
    }
    let answer = serde_json::json!({
        "hash": p.hash,
        "type": p.format.media_type(),
        "width": p.width,
        "height": p.height,
    });
    (
        [(header::CONTENT_TYPE, "application/json")],
        answer.to_string(),
    )
        .into_response()
}

/// `GET /slides/HASH`: a kept slide image, as `image/png` or `image/jpeg`.
pub(super) async fn image(State(app): State<App>, Path(hash): Path<String>) -> Response {
    if !picture::is_hash(&hash) {
        return refuse(
            StatusCode::BAD_REQUEST,
            "a slide image is named by the 64 lower-case hex digits of its SHA-256",
        );
    }
    let found = match app.zone.send(GetSlide { hash: hash.clone() }).await {
        Ok(found) => found,
        Err(e) => return refuse(StatusCode::SERVICE_UNAVAILABLE, e),
    };
    let found = match (found, &app.slides) {
        (Some(b), _) => Some(b),
        (None, Some(shared)) => shared.get(&hash, false).await.ok(),
        (None, None) => None,
    };
    let Some(bytes) = found else {
        return (
            StatusCode::NOT_FOUND,
            "no slide image with that hash here\n",
        )
            .into_response();
    };
    let kind = Format::sniff(&bytes).map_or("application/octet-stream", Format::media_type);
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CACHE_CONTROL, "public, max-age=31536000, immutable"),
        ],
        bytes,
    )
        .into_response()
}
