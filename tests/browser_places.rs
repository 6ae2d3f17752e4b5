//! The page's acoustic places in real Chromium: both drawn on the floor,
//! and the page saying which one you are in as you walk onto the stage and
//! to the table. In a test binary of its own: run after the other view
//! tests in one process, its page was seen to stall (two animation frames
//! and two pose messages in 30 s) where alone it never did.

mod common;

use common::cdp::{Chrome, chromium, screenshot_dir};
use common::process::start_host;

#[actix_rt::test]
async fn the_page_draws_the_places_and_says_which_one_you_are_in() {
    let Some(chrome) = chromium() else { return };
    let _alone = common::cdp::ONE_BROWSER.lock().await;
    let (_host, ws_url) = start_host(&[]);
    let http = ws_url.replace("ws://", "http://").replace("/ws", "/");
    let mut page = Chrome::open(chrome, &format!("{http}?name=Walker")).await;
    page.wait_for(
        "window.livingspace && window.livingspace.joined",
        "joined",
        30,
    )
    .await;
    // Both places are drawn on the floor (and on the map).
    let drawn = page
        .eval("window.livingspace.room().places.map(p => p.id).join(',')")
        .await;
    assert_eq!(drawn, "at_table,stage");
    // A participant starts 3 m before the board, between the two places.
    let place =
        "window.livingspace.place === PLACE && document.getElementById('place').textContent";
    let none = page
        .wait_for(
            &place.replace("PLACE", "null"),
            "the page saying it is in no place",
            30,
        )
        .await;
    assert_eq!(none, "you are in no place");
    // Walking to the board: onto the stage.
    page.key("KeyW", true).await;
    let said = page
        .wait_for(
            &place.replace("PLACE", "'stage'"),
            "the page saying it is on the stage",
            30,
        )
        .await;
    page.key("KeyW", false).await;
    assert!(
        said.as_str()
            .unwrap()
            .contains("you are in stage (stage, heard by all)"),
        "{said}"
    );
    // Walking backwards, away from the board, off it and to the table.
    page.key("KeyS", true).await;
    page.wait_for(
        &place.replace("PLACE", "null"),
        "the page saying it left the stage",
        30,
    )
    .await;
    let at = page
        .wait_for(
            &place.replace("PLACE", "'at_table'"),
            "the page saying it is at the table",
            30,
        )
        .await;
    page.key("KeyS", false).await;
    assert!(
        at.as_str()
            .unwrap()
            .contains("you are in at_table (table, everyone at -3 dB)"),
        "{at}"
    );
    page.screenshot(&screenshot_dir().join("places.png")).await;
}
