//! JetStream buckets (KV and object store) made if missing, with the
//! settings this cluster needs. Imports nothing else of the crate but
//! `cluster::error` and the bus's size bound.

use crate::cluster::error::ClusterError;
use crate::cluster::limits::MAX_BUS_BYTES;

/// A JetStream object store, made if it is not there yet: its stream is
/// made here with the settings `create_object_store` would use, but
/// tolerating a stream another host made first.
pub(crate) async fn object_bucket(
    js: &async_nats::jetstream::Context,
    bucket: &str,
    description: &str,
    url: &str,
) -> Result<async_nats::jetstream::object_store::ObjectStore, ClusterError> {
    use async_nats::jetstream;
    let stream = jetstream::stream::Config {
        name: format!("OBJ_{bucket}"),
        description: Some(description.to_string()),
        subjects: vec![format!("$O.{bucket}.C.>"), format!("$O.{bucket}.M.>")],
        discard: jetstream::stream::DiscardPolicy::New,
        allow_rollup: true,
        allow_direct: true,
        ..Default::default()
    };
    let js_err = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
    js.get_or_create_stream(stream)
        .await
        .map_err(|e| js_err(&e))?;
    js.get_object_store(bucket).await.map_err(|e| js_err(&e))
}

/// A JetStream KV bucket, made if it is not there yet. Its stream is made
/// here as the KV convention has it, rather than through
/// `create_key_value`: that asks for the account's info first, which this
/// client cannot read from nats-server 2.9.
pub(crate) async fn kv_bucket(
    js: &async_nats::jetstream::Context,
    bucket: &str,
    description: &str,
    url: &str,
) -> Result<async_nats::jetstream::kv::Store, ClusterError> {
    use async_nats::jetstream;
    let stream = jetstream::stream::Config {
        name: format!("KV_{bucket}"),
        description: Some(description.to_string()),
        subjects: vec![format!("$KV.{bucket}.>")],
        max_messages_per_subject: 1,
        max_message_size: i32::try_from(MAX_BUS_BYTES).unwrap_or(i32::MAX),
        allow_rollup: true,
        deny_delete: true,
        allow_direct: true,
        discard: jetstream::stream::DiscardPolicy::New,
        ..Default::default()
    };
    let js_err = |e: &dyn std::fmt::Display| ClusterError::jetstream(url, e);
    js.get_or_create_stream(stream)
        .await
        .map_err(|e| js_err(&e))?;
    js.get_key_value(bucket).await.map_err(|e| js_err(&e))
}
