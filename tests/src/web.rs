//! Talking to a coordinator's web monitor over plain TCP, as a browser would but without one: a small HTTP/1.1
//! client (one request per connection, `Connection: close`, chunked bodies decoded) and a reader of its event
//! stream. Plain HTTP only; the browser test (tests/web/run.py) covers the page itself.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// How long one request may take on a loaded machine.
const TIMEOUT: Duration = Duration::from_secs(30);

/// An answer.
#[derive(Debug, Clone)]
pub struct Answer {
    /// The status code.
    pub status: u16,
    /// The headers, names lower-cased.
    pub headers: Vec<(String, String)>,
    /// The body.
    pub body: Vec<u8>,
}

impl Answer {
    /// The value of header `name` (lower case).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(header, _)| header == name).map(|(_, value)| value.as_str())
    }

    /// The body as JSON.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|error| panic!("not JSON ({error}): {}", String::from_utf8_lossy(&self.body)))
    }
}

/// `host:port` of a `http://host:port/` URL.
fn authority(url: &str) -> &str {
    url.trim_start_matches("http://").trim_end_matches('/')
}

/// Sends `METHOD PATH` to the monitor at `url` with `token` as the bearer token (`None`: no header).
fn send(url: &str, method: &str, path: &str, token: Option<&str>) -> BufReader<TcpStream> {
    let host = authority(url);
    let mut stream = TcpStream::connect(host).unwrap_or_else(|error| panic!("connecting to {host}: {error}"));
    stream.set_read_timeout(Some(TIMEOUT)).unwrap_or_else(|error| panic!("{error}"));
    let authorization = token.map(|token| format!("Authorization: Bearer {token}\r\n")).unwrap_or_default();
    let request = format!(
        "{method} {path} HTTP/1.1\r\nHost: {host}\r\n{authorization}Content-Length: 0\r\nConnection: close\r\n\r\n"
    );
    stream.write_all(request.as_bytes()).unwrap_or_else(|error| panic!("sending {method} {path}: {error}"));
    BufReader::new(stream)
}

/// Reads a status line and headers.
fn head(reader: &mut BufReader<TcpStream>) -> (u16, Vec<(String, String)>) {
    let mut line = String::new();
    reader.read_line(&mut line).unwrap_or_else(|error| panic!("reading the status line: {error}"));
    let status = line.split(' ').nth(1).and_then(|code| code.parse().ok()).unwrap_or_else(|| panic!("status {line:?}"));
    let mut headers = Vec::new();
    loop {
        line.clear();
        reader.read_line(&mut line).unwrap_or_else(|error| panic!("reading a header: {error}"));
        let text = line.trim_end();
        if text.is_empty() {
            return (status, headers);
        }
        if let Some((name, value)) = text.split_once(':') {
            headers.push((name.trim().to_ascii_lowercase(), value.trim().to_owned()));
        }
    }
}

/// Reads one chunk of a chunked body; empty at its end.
fn chunk(reader: &mut BufReader<TcpStream>) -> Vec<u8> {
    let mut line = String::new();
    reader.read_line(&mut line).unwrap_or_else(|error| panic!("reading a chunk size: {error}"));
    let size = usize::from_str_radix(line.trim(), 16).unwrap_or_else(|_| panic!("chunk size {line:?}"));
    let mut data = vec![0; size + 2];
    reader.read_exact(&mut data).unwrap_or_else(|error| panic!("reading a chunk: {error}"));
    data.truncate(size);
    data
}

/// `METHOD PATH` on the monitor at `url`, with `token`; the whole answer.
pub fn call(url: &str, method: &str, path: &str, token: Option<&str>) -> Answer {
    let mut reader = send(url, method, path, token);
    let (status, headers) = head(&mut reader);
    let chunked = headers.iter().any(|(name, value)| name == "transfer-encoding" && value.contains("chunked"));
    let mut body = Vec::new();
    if chunked {
        loop {
            let data = chunk(&mut reader);
            if data.is_empty() {
                break;
            }
            body.extend(data);
        }
    } else {
        reader.read_to_end(&mut body).unwrap_or_else(|error| panic!("reading the body: {error}"));
    }
    Answer { status, headers, body }
}

/// An open event stream.
pub struct EventStream {
    /// The connection, past the head.
    reader: BufReader<TcpStream>,
    /// Text received and not yet split into events.
    pending: String,
}

impl EventStream {
    /// Opens `GET /api/events?QUERY`; panics unless the answer is 200.
    pub fn open(url: &str, query: &str, token: Option<&str>) -> EventStream {
        let mut reader = send(url, "GET", &format!("/api/events?{query}"), token);
        let (status, _) = head(&mut reader);
        assert_eq!(status, 200, "the event stream opens");
        EventStream { reader, pending: String::new() }
    }

    /// The next event (name, data as JSON), skipping comments; `None` once `timeout` passed or the stream ended.
    pub fn next(&mut self, timeout: Duration) -> Option<(String, serde_json::Value)> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(end) = self.pending.find("\n\n") {
                let block: String = self.pending.drain(..end + 2).collect();
                if block.starts_with(':') {
                    continue;
                }
                let (mut name, mut data) = (String::from("message"), String::new());
                for line in block.lines() {
                    if let Some(value) = line.strip_prefix("event:") {
                        name = value.trim().to_owned();
                    } else if let Some(value) = line.strip_prefix("data:") {
                        data.push_str(value.trim());
                    }
                }
                let data = serde_json::from_str(&data).unwrap_or(serde_json::Value::Null);
                return Some((name, data));
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            let _ = self.reader.get_ref().set_read_timeout(Some(left.max(Duration::from_millis(1))));
            let mut line = String::new();
            match self.reader.read_line(&mut line) {
                Ok(0) | Err(_) => return None,
                Ok(_) => {}
            }
            let Ok(size) = usize::from_str_radix(line.trim(), 16) else { continue };
            if size == 0 {
                return None;
            }
            let mut data = vec![0; size + 2];
            if self.reader.read_exact(&mut data).is_err() {
                return None;
            }
            data.truncate(size);
            self.pending.push_str(&String::from_utf8_lossy(&data));
        }
    }
}
