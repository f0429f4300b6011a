//! A browser's websocket message, checked against the Biennale site, without and with a token.
#![no_main]
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use transhumus_proto::site::Site;
use transhumus_ws_bridge::{parse_command, Token};

fn site() -> &'static Site {
    static SITE: OnceLock<Site> = OnceLock::new();
    SITE.get_or_init(|| Site::load("venice-2015").expect("built-in site"))
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let token = Token::new("fuzz-operator-token-0123456789abcdef");
    if let Ok(command) = parse_command(text, site(), None) {
        let _ = command.patches(site());
    }
    if let Ok(command) = parse_command(text, site(), token.as_ref()) {
        let _ = command.patches(site());
    }
});
