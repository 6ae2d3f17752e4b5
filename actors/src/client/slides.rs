//! Bringing slides from files (`join --slides`): each image is uploaded to
//! the host the member joined (`POST /slides` beside its `/ws`, over plain
//! HTTP like the socket, with the member's resume token), and the hashes
//! the host answers become the board's deck in one intent, applied in the
//! board's order. Uses `client::acts` (to send the intent) only.

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use world::objects::{Intent, Slide};

use crate::client::acts::Acts;

/// One image to bring: its name (the slide's title) and its bytes.
#[derive(Debug, Clone)]
pub struct SlideFile {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// The host's `http://HOST:PORT/PREFIX/slides` for its `ws://…/ws`, as
/// the address to connect to and the request's path.
fn upload_target(ws_url: &str) -> Result<(String, String), String> {
    let rest = ws_url
        .strip_prefix("ws://")
        .ok_or_else(|| format!("{ws_url}: slides go to a ws:// host"))?;
    let (authority, path) = rest.split_once('/').unwrap_or((rest, "ws"));
    let prefix = path.strip_suffix("ws").unwrap_or("");
    Ok((authority.to_string(), format!("/{prefix}slides")))
}

/// Uploads one image; answers with its hash, or the host's reason.
pub async fn upload_slide(
    ws_url: &str,
    resume_token: &str,
    bytes: &[u8],
) -> Result<String, String> {
    let (authority, path) = upload_target(ws_url)?;
    let mut tcp = tokio::net::TcpStream::connect(&authority)
        .await
        .map_err(|e| format!("cannot reach {authority}: {e}"))?;
    let head = format!(
        "POST {path} HTTP/1.1\r\nHost: {authority}\r\nAuthorization: Bearer {resume_token}\r\nContent-Type: application/octet-stream\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        bytes.len()
    );
    // A host that refuses before reading the body may close while it is
    // still being sent: its answer is read as it comes, beside the sending.
    let (mut rx, mut tx) = tcp.split();
    let sending = async {
        tx.write_all(head.as_bytes()).await?;
        tx.write_all(bytes).await
    };
    let mut answer = Vec::new();
    let (sent, read) = tokio::join!(sending, rx.read_to_end(&mut answer));
    let text = String::from_utf8_lossy(&answer);
    let Some((status_line, rest)) = text.split_once("\r\n") else {
        return Err(match (sent, read) {
            (Err(e), _) | (_, Err(e)) => format!("the upload failed: {e}"),
            _ => "the host answered nothing".to_string(),
        });
    };
    let body = rest.split_once("\r\n\r\n").map_or("", |(_, b)| b).trim();
    let code = status_line.split_whitespace().nth(1).unwrap_or("");
    if code != "200" {
        return Err(format!("the host refused it ({code}): {body}"));
    }
    let v: serde_json::Value = serde_json::from_str(body)
        .map_err(|e| format!("the host's answer is not JSON ({e}): {body}"))?;
    v["hash"]
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| format!("the host's answer has no hash: {body}"))
}

/// Uploads `files` in order and makes them `board`'s deck; answers with
/// the board's version after the change, or what went wrong (naming the
/// file).
pub async fn bring_slides(
    acts: &Acts,
    ws_url: &str,
    resume_token: &str,
    board: &str,
    files: &[SlideFile],
) -> Result<u64, String> {
    let mut slides = Vec::with_capacity(files.len());
    for f in files {
        let hash = upload_slide(ws_url, resume_token, &f.bytes)
            .await
            .map_err(|e| format!("{}: {e}", f.name))?;
        slides.push(Slide {
            title: f.name.clone(),
            bullets: Vec::new(),
            image: Some(hash),
        });
    }
    let intent = Intent::Deck {
        board: board.to_string(),
        slides,
    };
    match acts.act(intent).await {
        Some(net::Outcome::Applied { version, .. }) => Ok(version),
        Some(net::Outcome::Refused { message, .. }) => {
            Err(format!("the deck was refused: {message}"))
        }
        None => Err("no answer to the deck (the connection ended)".to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_upload_goes_beside_the_socket() {
        assert_eq!(
            upload_target("ws://127.0.0.1:7878/ws").unwrap(),
            ("127.0.0.1:7878".into(), "/slides".into())
        );
        assert_eq!(
            upload_target("ws://h:80/meet/ws").unwrap(),
            ("h:80".into(), "/meet/slides".into())
        );
    }
}
