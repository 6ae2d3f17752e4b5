//! The zone's side of slide images: whose upload it is (an HTTP request
//! shows its member by the member's resume token) and whether that member
//! may change the slides ([`crate::host::meeting::Meeting::may_present`]),
//! keeping a checked image in the store (durably, before the upload is
//! answered) and serving it back, and the check a deck intent passes
//! before it is applied in the zone's one order: its sender may present,
//! and every image it names is kept here. In a cluster the image goes to
//! the zone's object store too, so that every host serves it. Uses the
//! zone, its store and `cluster::avatars` (the object store of files).

use actix::prelude::*;
use world::AvatarId;
use world::objects::{Intent, Refusal};

use crate::host::zone::Zone;

/// Why an upload is not taken.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UploadRefused {
    /// No member connected here has that resume token (HTTP 401).
    #[error("no member connected to this host has that resume token; join first")]
    NotAMember,
    /// The member may not change the slides (HTTP 403): why, in words.
    #[error("{0}")]
    NotPresenter(String),
    /// The store could not keep it (HTTP 503).
    #[error("the host cannot keep it now ({0}); try again later")]
    Store(String),
}

impl UploadRefused {
    /// The HTTP status it is answered with.
    #[must_use]
    pub fn status(&self) -> axum::http::StatusCode {
        use axum::http::StatusCode;
        match self {
            UploadRefused::NotAMember => StatusCode::UNAUTHORIZED,
            UploadRefused::NotPresenter(_) => StatusCode::FORBIDDEN,
            UploadRefused::Store(_) => StatusCode::SERVICE_UNAVAILABLE,
        }
    }
}

/// Which member here an upload's resume token names, if that member may
/// change the slides.
#[derive(Message, Debug)]
#[rtype(result = "Result<AvatarId, UploadRefused>")]
pub struct MayUpload {
    pub token: String,
}

/// Keep a checked slide image (`world::objects::picture::check` passed,
/// off the zone's thread) under its hash, for member `by`.
#[derive(Message, Debug)]
#[rtype(result = "Result<(), UploadRefused>")]
pub struct KeepSlide {
    pub by: AvatarId,
    pub hash: String,
    pub bytes: Vec<u8>,
}

/// A slide image by hash, from the store (for `GET /slides/HASH`).
#[derive(Message, Debug)]
#[rtype(result = "Option<Vec<u8>>")]
pub struct GetSlide {
    pub hash: String,
}

impl Zone {
    /// Why member `id`'s intent may not be applied, if it is a deck that
    /// it may not present or that names an image this host does not keep.
    pub(super) fn deck_refusal(&self, id: AvatarId, intent: &Intent) -> Option<Refusal> {
        let Intent::Deck { slides, .. } = intent else {
            return None;
        };
        if let Err(why) = self.meeting.may_present(id) {
            return Some(Refusal::NotPresenter(why));
        }
        let store = self.store.as_ref()?;
        for (i, s) in slides.iter().enumerate() {
            let Some(hash) = &s.image else { continue };
            if !world::objects::picture::is_hash(hash) {
                // The room's own rules say why.
                return None;
            }
            match store.has_slide(hash) {
                Ok(true) => {}
                Ok(false) => {
                    return Some(Refusal::BadDeck(format!(
                        "slide {}'s image {hash} was never uploaded to this host; upload it first (POST /slides)",
                        i + 1
                    )));
                }
                Err(e) => return Some(Refusal::StoreUnavailable(e.to_string())),
            }
        }
        None
    }
}

impl Handler<MayUpload> for Zone {
    type Result = Result<AvatarId, UploadRefused>;

    fn handle(&mut self, msg: MayUpload, _ctx: &mut Self::Context) -> Self::Result {
        let id = self
            .roster
            .by_resume_token(&msg.token)
            .ok_or(UploadRefused::NotAMember)?;
        self.meeting
            .may_present(id)
            .map_err(UploadRefused::NotPresenter)?;
        Ok(id)
    }
}

impl Handler<KeepSlide> for Zone {
    type Result = ResponseFuture<Result<(), UploadRefused>>;

    /// Stores the image (committed when this answers); in a cluster, puts
    /// it in the zone's object store as well before answering.
    fn handle(&mut self, msg: KeepSlide, _ctx: &mut Self::Context) -> Self::Result {
        let kept = match &self.store {
            Some(store) => store
                .put_slides([(msg.hash.as_str(), msg.bytes.as_slice())])
                .map_err(|e| UploadRefused::Store(e.to_string())),
            None => Err(UploadRefused::Store("the host is shutting down".into())),
        };
        if let Err(e) = kept {
            return Box::pin(async { Err(e) });
        }
        tracing::info!(by = msg.by, hash = %msg.hash, bytes = msg.bytes.len(), "slide image kept");
        let shared = self.cluster.as_ref().map(|l| l.slides.clone());
        Box::pin(async move {
            if let Some(shared) = shared {
                shared
                    .put(&msg.hash, &msg.bytes)
                    .await
                    .map_err(|e| UploadRefused::Store(format!("the cluster's store: {e}")))?;
            }
            Ok(())
        })
    }
}

impl Handler<GetSlide> for Zone {
    type Result = Option<Vec<u8>>;

    /// The image from the store; `None` when unknown (or the store failed,
    /// which is logged).
    fn handle(&mut self, msg: GetSlide, _ctx: &mut Self::Context) -> Self::Result {
        match self.store.as_ref()?.slide(&msg.hash) {
            Ok(v) => v,
            Err(e) => {
                tracing::error!(error = %e, "cannot read a slide image");
                None
            }
        }
    }
}
