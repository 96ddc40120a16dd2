//! Scraping a coordinator's Prometheus metrics (`--metrics`) over real TCP, as Prometheus would.

use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::Duration;

/// The samples at `url` (`http://HOST:PORT/metrics`), by name with labels, e.g. `tilefarm_jobs{state="done"}`.
pub fn scrape(url: &str) -> HashMap<String, f64> {
    let (status, body) = get(url);
    assert!(status.starts_with("HTTP/1.1 200"), "GET {url}: {status}\n{body}");
    parse(&body)
}

/// One GET: the status line and the body.
pub fn get(url: &str) -> (String, String) {
    let rest = url.strip_prefix("http://").unwrap_or_else(|| panic!("{url} is not an http:// URL"));
    let (address, path) =
        rest.split_once('/').map_or((rest, "/".to_owned()), |(address, path)| (address, format!("/{path}")));
    let mut stream = TcpStream::connect(address).unwrap_or_else(|error| panic!("connecting to {address}: {error}"));
    let _ = stream.set_read_timeout(Some(Duration::from_secs(10)));
    let request = format!("GET {path} HTTP/1.1\r\nHost: {address}\r\nAccept: text/plain\r\n\r\n");
    stream.write_all(request.as_bytes()).unwrap_or_else(|error| panic!("sending to {address}: {error}"));
    let mut response = String::new();
    stream.read_to_string(&mut response).unwrap_or_else(|error| panic!("reading from {address}: {error}"));
    let (head, body) = response.split_once("\r\n\r\n").unwrap_or((&response, ""));
    (head.lines().next().unwrap_or_default().to_owned(), body.to_owned())
}

/// The text exposition format's samples; comments and malformed lines are skipped.
fn parse(body: &str) -> HashMap<String, f64> {
    body.lines()
        .filter(|line| !line.starts_with('#'))
        .filter_map(|line| {
            let (name, value) = line.rsplit_once(' ')?;
            Some((name.to_owned(), value.parse().ok()?))
        })
        .collect()
}
