//! A QR code of a link as SVG, for a questionnaire's public address on a poster or a slide:
//! drawn here, so no outside service learns the link. Pure.

use qrcodegen::{QrCode, QrCodeEcc};

/// The light border around the code, in modules, that scanners need (the standard's four).
const QUIET: i32 = 4;

/// An SVG document showing `text` as a QR code (medium error correction), or none when the
/// text is too long for any QR version.
pub fn svg(text: &str) -> Option<String> {
    let code = QrCode::encode_text(text, QrCodeEcc::Medium).ok()?;
    let size = code.size();
    let mut path = String::new();
    for y in 0..size {
        for x in 0..size {
            if code.get_module(x, y) {
                path.push_str(&format!("M{},{}h1v1h-1z", x + QUIET, y + QUIET));
            }
        }
    }
    let side = size + 2 * QUIET;
    Some(format!(
        r##"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {side} {side}" shape-rendering="crispEdges"><title>{}</title><rect width="{side}" height="{side}" fill="#fff"/><path d="{path}" fill="#000"/></svg>"##,
        escape(text)
    ))
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_becomes_a_square_code_with_its_quiet_zone_and_finder_patterns() {
        let link = "https://lab.example/q/abcdef1234";
        let drawn = svg(link).unwrap();
        let code = QrCode::encode_text(link, QrCodeEcc::Medium).unwrap();
        let side = code.size() + 8;
        assert!(drawn.contains(&format!(r#"viewBox="0 0 {side} {side}""#)));
        // The three finder patterns' corners are dark, just inside the quiet zone.
        for (x, y) in [(4, 4), (code.size() + 3, 4), (4, code.size() + 3)] {
            assert!(drawn.contains(&format!("M{x},{y}h1v1h-1z")), "({x},{y})");
        }
        assert!(drawn.contains(link), "the link is the picture's title");
        assert_eq!(
            svg("x".repeat(8000).as_str()),
            None,
            "too long for a QR code"
        );
    }
}
