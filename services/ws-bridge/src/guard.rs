//! The bridge's defences against exhaustion and guessing, as pure bookkeeping (time passed in).
//!
//! - [`Admission`]: how many TCP connections are open in all and per source address; a connection over
//!   either cap is refused before any byte of it is read.
//! - [`TokenThrottle`]: wrong operator tokens per source address, with an exponential back-off during
//!   which commands are refused unchecked, and a disconnect once too many were wrong.
//! - [`check_origin`]: whether a websocket upgrade comes from the dashboard's own page (or an allowed
//!   origin), so a page of another site opened in some browser on the network cannot read or steer.
//! - [`open_files_limit`]: the soft `RLIMIT_NOFILE` read from `/proc/self/limits`, so the connection cap
//!   never lets the process run out of descriptors.
//!
//! No socket and no clock here; `listen` and `server` do the I/O.

use std::collections::HashMap;
use std::net::IpAddr;
use std::time::{Duration, Instant};

/// Default cap on open TCP connections (HTTP requests, websocket handshakes and pages together).
pub const DEFAULT_MAX_CONNECTIONS: usize = 512;
/// Default cap on open TCP connections from one source address.
pub const DEFAULT_MAX_PER_IP: usize = 64;
/// Default cap on open websocket pages; the difference with [`DEFAULT_MAX_CONNECTIONS`] is kept for
/// short HTTP requests (`/healthz`, the page's files), so pages can never take every slot.
pub const DEFAULT_MAX_PAGES: usize = 256;
/// Descriptors kept free beside the connection cap (bus sockets, files, the listener, log).
pub const RESERVED_DESCRIPTORS: usize = 64;

/// Wrong tokens from one address that cost nothing (typing mistakes).
pub const DEFAULT_FREE_FAILURES: u32 = 3;
/// Back-off after the first failure beyond the free ones; it doubles at each further failure.
pub const DEFAULT_BACKOFF_BASE: Duration = Duration::from_secs(1);
/// Longest back-off.
pub const DEFAULT_BACKOFF_MAX: Duration = Duration::from_secs(60);
/// Wrong tokens from one address after which its websocket is closed (and closed again at each
/// further wrong token or command during the back-off).
pub const DEFAULT_DISCONNECT_AFTER: u32 = 10;
/// An address with no wrong token for this long starts afresh.
pub const DEFAULT_FORGET_AFTER: Duration = Duration::from_secs(600);
/// Addresses remembered by the throttle; beyond, the one quiet for longest is forgotten.
pub const MAX_TRACKED_ADDRESSES: usize = 4096;

/// The address a client is counted under: IPv4 as is (an IPv4-mapped IPv6 address as its IPv4), IPv6
/// by its /64 prefix, since one host is usually given a whole /64 and could otherwise take one
/// address per connection or per guess.
pub fn client_key(ip: IpAddr) -> IpAddr {
    match ip {
        IpAddr::V4(v4) => IpAddr::V4(v4),
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => IpAddr::V4(v4),
            None => {
                let mut segments = v6.segments();
                segments[4..].fill(0);
                IpAddr::V6(segments.into())
            }
        },
    }
}

/// Why a connection was refused before it was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ConnRefusal {
    /// The global cap is reached.
    #[error("{0} connections open, the most accepted (--max-connections)")]
    Full(usize),
    /// This address has too many connections open.
    #[error(
        "{0} connections open from this address, the most accepted (--max-connections-per-ip)"
    )]
    PerIp(usize),
}

/// Open connections, in all and per address.
#[derive(Debug)]
pub struct Admission {
    max_total: usize,
    max_per_ip: usize,
    total: usize,
    per_ip: HashMap<IpAddr, usize>,
}

impl Admission {
    /// Caps of `max_total` connections (at least 1) and `max_per_ip` from one address (at least 1).
    pub fn new(max_total: usize, max_per_ip: usize) -> Admission {
        Admission {
            max_total: max_total.max(1),
            max_per_ip: max_per_ip.max(1),
            total: 0,
            per_ip: HashMap::new(),
        }
    }

    /// Counts a new connection from `ip`, or says why it must be closed at once.
    pub fn admit(&mut self, ip: IpAddr) -> Result<(), ConnRefusal> {
        let ip = client_key(ip);
        if self.total >= self.max_total {
            return Err(ConnRefusal::Full(self.total));
        }
        let open = self.per_ip.get(&ip).copied().unwrap_or(0);
        if open >= self.max_per_ip {
            return Err(ConnRefusal::PerIp(open));
        }
        self.total += 1;
        self.per_ip.insert(ip, open + 1);
        Ok(())
    }

    /// A connection from `ip` closed.
    pub fn release(&mut self, ip: IpAddr) {
        let ip = client_key(ip);
        if let Some(open) = self.per_ip.get_mut(&ip) {
            *open -= 1;
            self.total = self.total.saturating_sub(1);
            if *open == 0 {
                self.per_ip.remove(&ip);
            }
        }
    }

    /// Connections open now.
    pub fn open(&self) -> usize {
        self.total
    }
}

/// How the throttle is tuned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrottleConfig {
    /// Failures without back-off.
    pub free_failures: u32,
    /// First back-off, doubling afterwards.
    pub backoff_base: Duration,
    /// Longest back-off.
    pub backoff_max: Duration,
    /// Failures after which the page is disconnected.
    pub disconnect_after: u32,
    /// Quiet time after which an address is forgotten.
    pub forget_after: Duration,
}

impl Default for ThrottleConfig {
    fn default() -> Self {
        ThrottleConfig {
            free_failures: DEFAULT_FREE_FAILURES,
            backoff_base: DEFAULT_BACKOFF_BASE,
            backoff_max: DEFAULT_BACKOFF_MAX,
            disconnect_after: DEFAULT_DISCONNECT_AFTER,
            forget_after: DEFAULT_FORGET_AFTER,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Failures {
    count: u32,
    blocked_until: Instant,
    last: Instant,
}

/// What the throttle says about a wrong token just seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Failure {
    /// Wrong tokens from this address so far (within the forget time).
    pub count: u32,
    /// Commands from this address are refused unchecked for this long.
    pub backoff: Duration,
    /// Close the page now.
    pub disconnect: bool,
}

/// Wrong operator tokens per source address.
#[derive(Debug)]
pub struct TokenThrottle {
    config: ThrottleConfig,
    entries: HashMap<IpAddr, Failures>,
}

impl TokenThrottle {
    /// An empty throttle.
    pub fn new(config: ThrottleConfig) -> TokenThrottle {
        TokenThrottle {
            config,
            entries: HashMap::new(),
        }
    }

    /// The back-off still running for `ip` at `now` (commands must be refused without looking at the
    /// token), with whether the page should be closed; `None` when its commands may be checked.
    pub fn blocked(&mut self, ip: IpAddr, now: Instant) -> Option<(Duration, bool)> {
        let ip = client_key(ip);
        let entry = self.live(ip, now)?;
        let left = entry.blocked_until.saturating_duration_since(now);
        (!left.is_zero()).then_some((left, entry.count >= self.config.disconnect_after))
    }

    /// Records a wrong token from `ip` at `now`.
    pub fn failed(&mut self, ip: IpAddr, now: Instant) -> Failure {
        let ip = client_key(ip);
        let count = self.live(ip, now).map_or(0, |e| e.count) + 1;
        let beyond = count.saturating_sub(self.config.free_failures);
        let backoff = if beyond == 0 {
            Duration::ZERO
        } else {
            let factor = 2u32.saturating_pow(beyond.min(31) - 1);
            self.config
                .backoff_base
                .saturating_mul(factor)
                .min(self.config.backoff_max)
        };
        if !self.entries.contains_key(&ip) && self.entries.len() >= MAX_TRACKED_ADDRESSES {
            self.forget_quietest();
        }
        self.entries.insert(
            ip,
            Failures {
                count,
                blocked_until: now + backoff,
                last: now,
            },
        );
        Failure {
            count,
            backoff,
            disconnect: count >= self.config.disconnect_after,
        }
    }

    /// A right token from `ip`: its failures are forgotten.
    pub fn succeeded(&mut self, ip: IpAddr) {
        self.entries.remove(&client_key(ip));
    }

    /// Addresses remembered now.
    pub fn tracked(&self) -> usize {
        self.entries.len()
    }

    fn live(&mut self, ip: IpAddr, now: Instant) -> Option<Failures> {
        let entry = *self.entries.get(&ip)?;
        let quiet = now.saturating_duration_since(entry.last);
        let free = now >= entry.blocked_until;
        if free && quiet >= self.config.forget_after {
            self.entries.remove(&ip);
            return None;
        }
        Some(entry)
    }

    fn forget_quietest(&mut self) {
        if let Some(ip) = self
            .entries
            .iter()
            .min_by_key(|(_, e)| e.last)
            .map(|(ip, _)| *ip)
        {
            self.entries.remove(&ip);
        }
    }
}

/// Why a websocket upgrade was refused for its `Origin`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OriginRefusal {
    /// `Origin: null` (a sandboxed frame, a `file://` page, a data URL).
    #[error("origin `null` is not accepted")]
    Null,
    /// A page of another site.
    #[error("origin `{0}` is neither this dashboard's nor one given with --allow-origin")]
    Foreign(String),
}

/// Whether a websocket upgrade with this `Origin` header, on a request for this `Host`, is accepted.
///
/// - No `Origin`: accepted. Browsers always send one on websocket handshakes, so the attack by a web
///   page always carries one; a client without it is a script or a tool run by someone who can reach
///   the port anyway (and commands still need the token).
/// - The dashboard's own origin (`http(s)://` + the request's `Host`, default ports ignored): accepted.
/// - An origin in `allowed` (compared without case and trailing `/`): accepted.
/// - `null` and anything else: refused.
pub fn check_origin(
    origin: Option<&str>,
    host: Option<&str>,
    allowed: &[String],
) -> Result<(), OriginRefusal> {
    let Some(origin) = origin.map(str::trim) else {
        return Ok(());
    };
    let normal = normalise_origin(origin);
    if normal == "null" {
        return Err(OriginRefusal::Null);
    }
    if allowed.iter().any(|a| normalise_origin(a) == normal) {
        return Ok(());
    }
    let authority = normal
        .strip_prefix("http://")
        .map(|a| a.strip_suffix(":80").unwrap_or(a))
        .or_else(|| {
            normal
                .strip_prefix("https://")
                .map(|a| a.strip_suffix(":443").unwrap_or(a))
        });
    if let (Some(authority), Some(host)) = (authority, host) {
        let host = host.trim().to_ascii_lowercase();
        let host = host
            .strip_suffix(":80")
            .or_else(|| host.strip_suffix(":443"))
            .unwrap_or(&host);
        if !authority.is_empty() && authority == host {
            return Ok(());
        }
    }
    Err(OriginRefusal::Foreign(
        origin.chars().take(100).collect::<String>(),
    ))
}

/// An origin as compared: trimmed, lower case, without a trailing `/`.
pub fn normalise_origin(origin: &str) -> String {
    origin.trim().trim_end_matches('/').to_ascii_lowercase()
}

/// The soft limit on open files from the text of `/proc/self/limits`; `None` if absent or unlimited.
pub fn open_files_limit(limits: &str) -> Option<usize> {
    let line = limits.lines().find(|l| l.starts_with("Max open files"))?;
    line.trim_start_matches("Max open files")
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// The connection cap to use: `wanted`, lowered so that it and [`RESERVED_DESCRIPTORS`] fit in
/// `descriptors` (when known). Returns the cap and whether it was lowered.
pub fn connection_cap(wanted: usize, descriptors: Option<usize>) -> (usize, bool) {
    match descriptors {
        Some(limit) if wanted + RESERVED_DESCRIPTORS > limit => {
            (limit.saturating_sub(RESERVED_DESCRIPTORS).max(1), true)
        }
        _ => (wanted.max(1), false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(last: u8) -> IpAddr {
        IpAddr::from([10, 0, 0, last])
    }

    #[test]
    fn admission_caps_in_all_and_per_address_and_releases() {
        let mut a = Admission::new(5, 2);
        assert_eq!(a.admit(ip(1)), Ok(()));
        assert_eq!(a.admit(ip(1)), Ok(()));
        assert_eq!(a.admit(ip(1)), Err(ConnRefusal::PerIp(2)));
        assert_eq!(a.admit(ip(2)), Ok(()));
        assert_eq!(a.admit(ip(3)), Ok(()));
        assert_eq!(a.admit(ip(4)), Ok(()));
        assert_eq!(a.open(), 5);
        assert_eq!(a.admit(ip(5)), Err(ConnRefusal::Full(5)));
        a.release(ip(1));
        assert_eq!(a.open(), 4);
        assert_eq!(a.admit(ip(1)), Ok(()));
        // Releasing an address that has nothing open changes nothing.
        a.release(ip(9));
        assert_eq!(a.open(), 5);
        for i in [1, 1, 2, 3, 4] {
            a.release(ip(i));
        }
        assert_eq!(a.open(), 0);
        assert!(a.per_ip.is_empty(), "no address left behind");
        assert!(ConnRefusal::PerIp(2)
            .to_string()
            .contains("--max-connections-per-ip"));
    }

    #[test]
    fn ipv6_clients_are_counted_by_their_64_prefix() {
        let a: IpAddr = "2001:db8:1:2::1".parse().expect("v6");
        let b: IpAddr = "2001:db8:1:2:ffff:1:2:3".parse().expect("v6");
        let other: IpAddr = "2001:db8:1:3::1".parse().expect("v6");
        let mapped: IpAddr = "::ffff:10.0.0.5".parse().expect("mapped");
        assert_eq!(client_key(a), client_key(b));
        assert_ne!(client_key(a), client_key(other));
        assert_eq!(client_key(mapped), ip(5));
        let mut admission = Admission::new(10, 2);
        assert_eq!(admission.admit(a), Ok(()));
        assert_eq!(admission.admit(b), Ok(()));
        assert_eq!(admission.admit(b), Err(ConnRefusal::PerIp(2)), "same /64");
        assert_eq!(admission.admit(other), Ok(()));
        admission.release(a);
        assert_eq!(admission.admit(b), Ok(()));
        let mut throttle = TokenThrottle::new(ThrottleConfig::default());
        let t0 = Instant::now();
        for _ in 0..4 {
            throttle.failed(a, t0);
        }
        assert!(
            throttle.blocked(b, t0).is_some(),
            "guessing from the same /64"
        );
        assert!(throttle.blocked(other, t0).is_none());
        throttle.failed(mapped, t0);
        assert_eq!(
            throttle.failed(ip(5), t0).count,
            2,
            "a mapped address is its IPv4"
        );
    }

    #[test]
    fn wrong_tokens_back_off_exponentially_then_disconnect() {
        let mut t = TokenThrottle::new(ThrottleConfig::default());
        let t0 = Instant::now();
        let a = ip(5);
        for n in 1..=3 {
            let f = t.failed(a, t0);
            assert_eq!(
                (f.count, f.backoff, f.disconnect),
                (n, Duration::ZERO, false)
            );
            assert_eq!(t.blocked(a, t0), None, "typos are free");
        }
        let f = t.failed(a, t0);
        assert_eq!(f.backoff, Duration::from_secs(1));
        assert_eq!(t.blocked(a, t0), Some((Duration::from_secs(1), false)));
        assert_eq!(
            t.blocked(ip(6), t0),
            None,
            "other addresses are not blocked"
        );
        let later = t0 + Duration::from_secs(1);
        assert_eq!(t.blocked(a, later), None);
        assert_eq!(t.failed(a, later).backoff, Duration::from_secs(2));
        let mut now = later;
        let mut backoffs = Vec::new();
        for _ in 6..=10 {
            now += Duration::from_secs(120);
            backoffs.push(t.failed(a, now).backoff.as_secs());
        }
        assert_eq!(backoffs, [4, 8, 16, 32, 60], "doubling, capped at 60 s");
        assert_eq!(t.blocked(a, now), Some((Duration::from_secs(60), true)));
        assert!(t.failed(a, now).disconnect);
        t.succeeded(a);
        assert_eq!(t.blocked(a, now), None);
        assert_eq!(t.failed(a, now).count, 1, "a right token starts afresh");
    }

    #[test]
    fn a_quiet_address_is_forgotten_and_the_table_is_bounded() {
        let mut t = TokenThrottle::new(ThrottleConfig::default());
        let t0 = Instant::now();
        for _ in 0..5 {
            t.failed(ip(1), t0);
        }
        let much_later = t0 + DEFAULT_FORGET_AFTER + Duration::from_secs(120);
        assert_eq!(t.blocked(ip(1), much_later), None);
        assert_eq!(t.failed(ip(1), much_later).count, 1);
        for i in 0..(MAX_TRACKED_ADDRESSES as u32 + 10) {
            let addr = IpAddr::from(std::net::Ipv4Addr::from(0x0a00_0000 + i));
            t.failed(addr, t0 + Duration::from_millis(u64::from(i)));
        }
        assert_eq!(t.tracked(), MAX_TRACKED_ADDRESSES);
    }

    #[test]
    fn origins_same_site_allowed_list_absent_null_and_foreign() {
        let allowed = vec!["https://Dashboard.example.org/".to_owned()];
        let host = Some("10.0.0.2:8080");
        assert_eq!(check_origin(None, host, &[]), Ok(()));
        assert_eq!(
            check_origin(Some("http://10.0.0.2:8080"), host, &[]),
            Ok(())
        );
        assert_eq!(
            check_origin(Some("https://10.0.0.2:8080"), host, &[]),
            Ok(())
        );
        assert_eq!(
            check_origin(Some("http://tablet.local"), Some("TABLET.local:80"), &[]),
            Ok(())
        );
        assert_eq!(
            check_origin(
                Some("https://dashboard.example.org"),
                Some("127.0.0.1:8080"),
                &allowed
            ),
            Ok(())
        );
        assert_eq!(
            check_origin(Some("null"), host, &allowed),
            Err(OriginRefusal::Null)
        );
        for foreign in [
            "http://evil.example.com",
            "http://10.0.0.2:8081",
            "http://10.0.0.2",
            "ftp://10.0.0.2:8080",
            "http://10.0.0.2:8080.evil.example.com",
            "",
        ] {
            let err = check_origin(Some(foreign), host, &allowed).expect_err(foreign);
            assert!(matches!(err, OriginRefusal::Foreign(_)), "{foreign}");
        }
        assert!(matches!(
            check_origin(Some("http://10.0.0.2:8080"), None, &[]),
            Err(OriginRefusal::Foreign(_))
        ));
        let long = format!("http://{}", "x".repeat(5000));
        let message = check_origin(Some(&long), host, &[])
            .expect_err("long")
            .to_string();
        assert!(message.len() < 200, "the echoed origin is cut");
    }

    #[test]
    fn descriptors_bound_the_connection_cap() {
        let limits = "Limit                     Soft Limit           Hard Limit           Units     \n\
                      Max cpu time              unlimited            unlimited            seconds   \n\
                      Max open files            1024                 524288               files     \n";
        assert_eq!(open_files_limit(limits), Some(1024));
        assert_eq!(
            open_files_limit("Max open files  unlimited unlimited files"),
            None
        );
        assert_eq!(open_files_limit(""), None);
        assert_eq!(connection_cap(512, Some(1024)), (512, false));
        assert_eq!(connection_cap(2000, Some(1024)), (960, true));
        assert_eq!(connection_cap(2000, None), (2000, false));
        assert_eq!(connection_cap(10, Some(20)), (1, true));
    }
}
