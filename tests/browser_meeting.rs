//! The meeting on the page, in real Chromium: a moderator's page shows a
//! native member's chat message of HTML as text, sends one of its own,
//! raises its hand, turns a native talker down in its own mix and mutes
//! them; the natives print what they were told.

mod common;

use common::cdp::{Chrome, chromium};
use common::process::{Proc, start_host};
use serde_json::Value;

/// Ada's avatar id, as the page knows her.
const ADA: &str = "([...window.livingspace.names()].find(([, n]) => n === 'Ada') || [null])[0]";

#[actix_rt::test]
async fn a_moderators_page_chats_raises_a_hand_sets_a_volume_and_mutes_a_native_talker() {
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let Some(chrome) = chromium() else { return };
    let (_host, ws_url) = start_host(&["--heartbeat", "1", "--moderator-token", "sesame"]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("bob.txt");
    std::fs::write(&script, "1.5 say <img src=x onerror=window.pwned=1> hi\n").unwrap();
    let bob = Proc::spawn(&[
        "join",
        &ws_url,
        "--name",
        "Bob",
        "--start",
        "1,1",
        "--duration",
        "60",
        "--script",
        script.to_str().unwrap(),
    ]);
    let ada = Proc::spawn(&[
        "join",
        &ws_url,
        "--name",
        "Ada",
        "--start=-1,1",
        "--duration",
        "60",
        "--mic",
        "sine:330",
    ]);
    bob.line_with("other(s) here", 20);
    ada.line_with("other(s) here", 20);

    let mut page = Chrome::open(chrome, &format!("{http}?name=Mod&moderator=sesame")).await;
    page.wait_for("window.livingspace.joined", "the page to join", 20)
        .await;
    // Shown as a moderator to everyone (the natives print the state).
    page.wait_for(
        "window.livingspace.meeting.state.moderators.includes(window.livingspace.me())",
        "the page a moderator",
        10,
    )
    .await;

    // Bob's message of HTML: shown as the text it is, never run.
    let shown = page
        .wait_for(
            "(t => t.includes('onerror') && t)(document.getElementById('chatlog').textContent)",
            "Bob's message shown",
            10,
        )
        .await;
    assert!(
        shown
            .as_str()
            .unwrap()
            .contains("Bob: <img src=x onerror=window.pwned=1> hi"),
        "{shown}"
    );
    assert_eq!(
        page.eval("document.querySelectorAll('#chatlog img').length")
            .await,
        0
    );
    assert_eq!(
        page.eval("typeof window.pwned").await,
        Value::String("undefined".into())
    );

    // The page's own message reaches the natives.
    page.eval(
        "document.getElementById('chattext').value = 'hello from the page'; \
         document.getElementById('chatform').requestSubmit()",
    )
    .await;
    let heard = bob.line_with("hello from the page", 10);
    assert!(heard.contains("chat Mod"), "{heard}");

    // A raised hand, in the host's queue.
    page.eval("document.getElementById('hand').click()").await;
    page.wait_for(
        "window.livingspace.meeting.state.hands.includes(window.livingspace.me())",
        "the page's hand up",
        10,
    )
    .await;
    bob.line_with("raised a hand", 10);
    // Shown over the page's own avatar too (the follow camera has it in view).
    page.wait_for(
        "document.getElementById('marks').textContent.includes('✋')",
        "the raised hand's mark",
        10,
    )
    .await;

    // Ada at 50 % in the page's own mix: kept by the host for it.
    let ada_id = page.eval(ADA).await;
    assert!(ada_id.as_u64().is_some(), "{ada_id}");
    page.eval(&format!(
        "(() => {{ const v = document.querySelector('#people li[data-id=\"{ada_id}\"] .volume'); \
         v.value = '50'; v.dispatchEvent(new Event('change')); }})()"
    ))
    .await;
    page.wait_for(
        &format!(
            "window.livingspace.meeting.mix.volumes.some(([w, p]) => w === {ada_id} && p === 50)"
        ),
        "Ada at 50% in the page's mix",
        10,
    )
    .await;

    // The moderator's page mutes Ada: she is told, everyone sees it.
    page.eval(&format!(
        "document.querySelector('#people li[data-id=\"{ada_id}\"] .modmute').click()"
    ))
    .await;
    page.wait_for(
        &format!("window.livingspace.meeting.state.muted.includes({ada_id})"),
        "Ada muted",
        10,
    )
    .await;
    let told = ada.line_with("muted Ada", 10);
    assert!(told.contains("Mod muted Ada"), "{told}");
    // Ignored: Ada's avatar greyed in the page's view, and back once heard.
    let ignore = |what: &str| {
        format!(
            "document.querySelector('#people li[data-id=\"{ada_id}\"] button').parentElement.querySelectorAll('button').forEach(b => {{ if (b.textContent === '{what}') b.click(); }})"
        )
    };
    page.eval(&ignore("ignore")).await;
    page.wait_for(
        &format!("window.livingspace.bodies().some(b => b.id === {ada_id} && b.greyed)"),
        "Ada's avatar greyed while ignored",
        10,
    )
    .await;
    page.eval(&ignore("hear")).await;
    page.wait_for(
        &format!("window.livingspace.bodies().some(b => b.id === {ada_id} && !b.greyed)"),
        "Ada's avatar in her colours again",
        10,
    )
    .await;
    let refused = page
        .eval("window.livingspace.meeting.outcomes.filter(o => o.kind === 'refused').length")
        .await;
    assert_eq!(refused, 0);
    let errors = page.console_errors().to_vec();
    assert!(errors.is_empty(), "the console showed errors: {errors:#?}");
}
