//! A tiny WebDriver client (W3C protocol over HTTP/1.1), for the dashboard's browser tests.
//!
//! Part of the test harness (used by `tests/tests/dashboard.rs` and `ws-fanout-bench`), std-only
//! besides `serde_json`. It speaks just enough of the protocol to drive chromedriver: sessions,
//! navigation, scripts, elements, pointer actions, window size and screenshots.

use std::fmt;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use serde_json::{json, Value};

/// The key under which WebDriver returns an element reference.
pub const ELEMENT_KEY: &str = "element-6066-11e4-a52e-4f735466cecf";

/// Why a WebDriver call failed.
#[derive(Debug)]
pub enum WebDriverError {
    /// The HTTP exchange itself failed.
    Io(std::io::Error),
    /// The response was not the JSON expected.
    Protocol(String),
    /// The driver answered with a WebDriver error.
    Driver {
        /// HTTP status.
        status: u16,
        /// WebDriver error code (`no such element`, ...).
        error: String,
        /// Its message.
        message: String,
    },
}

impl fmt::Display for WebDriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WebDriverError::Io(e) => write!(f, "webdriver i/o: {e}"),
            WebDriverError::Protocol(m) => write!(f, "webdriver protocol: {m}"),
            WebDriverError::Driver {
                status,
                error,
                message,
            } => write!(f, "webdriver {status} {error}: {message}"),
        }
    }
}

impl std::error::Error for WebDriverError {}

impl From<std::io::Error> for WebDriverError {
    fn from(e: std::io::Error) -> Self {
        WebDriverError::Io(e)
    }
}

/// One HTTP request to the driver at `addr`; the `value` of the JSON answer.
pub fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    body: Option<&Value>,
) -> Result<Value, WebDriverError> {
    let mut stream = TcpStream::connect_timeout(&addr, Duration::from_secs(5))?;
    stream.set_read_timeout(Some(Duration::from_secs(90)))?;
    let body = body.map(Value::to_string).unwrap_or_default();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json; charset=utf-8\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(head.as_bytes())?;
    stream.write_all(body.as_bytes())?;
    let (headers, payload) = read_response(&mut stream)?;
    let status: u16 = headers
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| WebDriverError::Protocol("no status line".into()))?;
    let answer: Value = serde_json::from_slice(&payload).map_err(|e| {
        WebDriverError::Protocol(format!(
            "answer is not JSON ({e}): {}",
            String::from_utf8_lossy(&payload)
        ))
    })?;
    let value = answer.get("value").cloned().unwrap_or(Value::Null);
    if status >= 400 {
        return Err(WebDriverError::Driver {
            status,
            error: value["error"].as_str().unwrap_or("unknown").to_owned(),
            message: value["message"].as_str().unwrap_or_default().to_owned(),
        });
    }
    Ok(value)
}

/// Reads one response: lower-cased headers and the body (by Content-Length, chunks, or to the end;
/// chromedriver keeps the connection open whatever `Connection: close` says).
fn read_response(stream: &mut TcpStream) -> Result<(String, Vec<u8>), WebDriverError> {
    let mut raw = Vec::new();
    let mut buf = [0u8; 16384];
    let split = loop {
        if let Some(i) = raw.windows(4).position(|w| w == b"\r\n\r\n") {
            break i;
        }
        let n = stream.read(&mut buf)?;
        if n == 0 {
            return Err(WebDriverError::Protocol(
                "connection closed before the headers".into(),
            ));
        }
        raw.extend_from_slice(&buf[..n]);
    };
    let headers = String::from_utf8_lossy(&raw[..split]).to_ascii_lowercase();
    let mut body = raw[split + 4..].to_vec();
    let length = headers
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse::<usize>().ok());
    if let Some(length) = length {
        while body.len() < length {
            let n = stream.read(&mut buf)?;
            if n == 0 {
                break;
            }
            body.extend_from_slice(&buf[..n]);
        }
        body.truncate(length);
    } else if headers.contains("transfer-encoding: chunked") {
        while !body.ends_with(b"0\r\n\r\n") {
            let n = stream.read(&mut buf)?;
            if n == 0 {
                break;
            }
            body.extend_from_slice(&buf[..n]);
        }
        body = dechunk(&body)?;
    } else {
        stream.read_to_end(&mut body)?;
    }
    Ok((headers, body))
}

fn dechunk(mut data: &[u8]) -> Result<Vec<u8>, WebDriverError> {
    let mut out = Vec::new();
    loop {
        let line_end = data
            .windows(2)
            .position(|w| w == b"\r\n")
            .ok_or_else(|| WebDriverError::Protocol("bad chunk".into()))?;
        let size_text = String::from_utf8_lossy(&data[..line_end]);
        let size = usize::from_str_radix(size_text.trim(), 16)
            .map_err(|_| WebDriverError::Protocol(format!("bad chunk size {size_text}")))?;
        data = &data[line_end + 2..];
        if size == 0 || data.len() < size {
            return Ok(out);
        }
        out.extend_from_slice(&data[..size]);
        data = data.get(size + 2..).unwrap_or_default();
    }
}

/// Decodes standard base64 (the screenshot encoding).
pub fn base64_decode(text: &str) -> Result<Vec<u8>, WebDriverError> {
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let mut acc = 0u32;
    let mut bits = 0;
    for c in text.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' | b'\n' | b'\r' => continue,
            _ => return Err(WebDriverError::Protocol("bad base64".into())),
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Ok(out)
}

/// An open browser session.
pub struct Session {
    addr: SocketAddr,
    id: String,
}

impl Session {
    /// Opens a Chrome/Chromium session with this browser binary and these command-line flags.
    pub fn chromium(
        addr: SocketAddr,
        binary: &str,
        args: &[String],
    ) -> Result<Session, WebDriverError> {
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {"binary": binary, "args": args},
        }}});
        let value = request(addr, "POST", "/session", Some(&caps))?;
        let id = value["sessionId"]
            .as_str()
            .ok_or_else(|| WebDriverError::Protocol(format!("no session id in {value}")))?
            .to_owned();
        Ok(Session { addr, id })
    }

    fn call(&self, method: &str, path: &str, body: Option<Value>) -> Result<Value, WebDriverError> {
        request(
            self.addr,
            method,
            &format!("/session/{}{path}", self.id),
            body.as_ref(),
        )
    }

    /// Navigates to `url`.
    pub fn goto(&self, url: &str) -> Result<(), WebDriverError> {
        self.call("POST", "/url", Some(json!({"url": url})))
            .map(drop)
    }

    /// Sets the window's outer size, CSS pixels.
    pub fn set_window_size(&self, width: u32, height: u32) -> Result<(), WebDriverError> {
        self.call(
            "POST",
            "/window/rect",
            Some(json!({"width": width, "height": height})),
        )
        .map(drop)
    }

    /// Runs a synchronous script (`return ...;`) with `args`; its result.
    pub fn execute(&self, script: &str, args: Vec<Value>) -> Result<Value, WebDriverError> {
        self.call(
            "POST",
            "/execute/sync",
            Some(json!({"script": script, "args": args})),
        )
    }

    /// Runs an asynchronous script; it must call `arguments[arguments.length - 1](result)`.
    pub fn execute_async(&self, script: &str, args: Vec<Value>) -> Result<Value, WebDriverError> {
        self.call(
            "POST",
            "/execute/async",
            Some(json!({"script": script, "args": args})),
        )
    }

    /// The first element matching a CSS selector (its WebDriver id).
    pub fn find(&self, css: &str) -> Result<String, WebDriverError> {
        let value = self.call(
            "POST",
            "/element",
            Some(json!({"using": "css selector", "value": css})),
        )?;
        value[ELEMENT_KEY]
            .as_str()
            .map(str::to_owned)
            .ok_or_else(|| WebDriverError::Protocol(format!("no element reference in {value}")))
    }

    /// Clicks (taps) an element at its centre, as a user would.
    pub fn click(&self, element: &str) -> Result<(), WebDriverError> {
        self.call(
            "POST",
            &format!("/element/{element}/click"),
            Some(json!({})),
        )
        .map(drop)
    }

    /// Types text into an element.
    pub fn send_keys(&self, element: &str, text: &str) -> Result<(), WebDriverError> {
        self.call(
            "POST",
            &format!("/element/{element}/value"),
            Some(json!({"text": text})),
        )
        .map(drop)
    }

    /// Whether an element is enabled.
    pub fn enabled(&self, element: &str) -> Result<bool, WebDriverError> {
        Ok(self
            .call("GET", &format!("/element/{element}/enabled"), None)?
            .as_bool()
            .unwrap_or(false))
    }

    /// A pointer press and release at viewport coordinates (CSS pixels), `pointer` being "mouse" or
    /// "touch".
    pub fn tap_at(&self, x: f64, y: f64, pointer: &str) -> Result<(), WebDriverError> {
        let actions = json!({"actions": [{
            "type": "pointer", "id": "finger", "parameters": {"pointerType": pointer},
            "actions": [
                {"type": "pointerMove", "duration": 0, "origin": "viewport", "x": x.round() as i64, "y": y.round() as i64},
                {"type": "pointerDown", "button": 0},
                {"type": "pause", "duration": 50},
                {"type": "pointerUp", "button": 0},
            ],
        }]});
        self.call("POST", "/actions", Some(actions))?;
        self.call("DELETE", "/actions", None).map(drop)
    }

    /// A PNG screenshot of the viewport.
    pub fn screenshot(&self) -> Result<Vec<u8>, WebDriverError> {
        let value = self.call("GET", "/screenshot", None)?;
        base64_decode(value.as_str().unwrap_or_default())
    }

    /// Closes the session (and the browser).
    pub fn quit(&self) -> Result<(), WebDriverError> {
        self.call("DELETE", "", None).map(drop)
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        let _ = self.quit();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_chunks_decode() {
        assert_eq!(base64_decode("aGVsbG8=").expect("b64"), b"hello");
        assert_eq!(
            base64_decode("iVBORw==").expect("b64"),
            [0x89, b'P', b'N', b'G']
        );
        assert!(base64_decode("a*b").is_err());
        assert_eq!(
            dechunk(b"5\r\nhello\r\n1\r\n!\r\n0\r\n\r\n").expect("chunks"),
            b"hello!"
        );
    }
}
