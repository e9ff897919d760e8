//! Zenoh session settings shared by every portpilot process (the onboard autopilot, the
//! SIL simulator node, the NMEA bridge): one place that turns command-line choices into a
//! `zenoh::Config`, so all of them speak the same way.
//!
//! Defaults are those of a vessel network or a SIL run on one host: peer mode, multicast
//! scouting **off** (peers meet only at the endpoints given, so parallel runs on one
//! machine never find each other), TCP endpoints written out in full
//! (`tcp/127.0.0.1:7447`). Authentication is zenoh's user/password scheme; access
//! control is a zenoh ACL file given with `config_file` (see the `hil` crate's secure
//! SIL configuration).
//!
//! Only with the `node` feature: the library core never links zenoh.

use std::fmt;
use std::path::PathBuf;

/// How a process joins the zenoh network.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NetConfig {
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7448`; empty: listen nowhere.
    pub listen: Vec<String>,
    /// Client mode (through a router) instead of peer mode.
    pub client: bool,
    /// Multicast scouting on (off by default: peers meet only at explicit endpoints).
    pub multicast: bool,
    /// User name and password for zenoh's user/password authentication.
    pub credentials: Option<(String, String)>,
    /// The `user:password` dictionary file a listening node checks peers against.
    pub credentials_file: Option<PathBuf>,
    /// A full zenoh configuration file (JSON5) applied first; the fields above are
    /// applied on top of it (e.g. an access-control list lives there).
    pub config_file: Option<PathBuf>,
    /// Zenoh's low-latency unicast transport: a publication is written to the link from
    /// the publishing thread instead of being handed to a transmit task, which saves a
    /// thread wake-up per message. Both ends of a link must have it; it replaces the
    /// QoS priorities (off with it).
    pub low_latency: bool,
}

/// A setting zenoh refused, with the key it was given for.
#[derive(Debug)]
pub struct NetConfigError {
    /// The configuration key (or file) at fault.
    pub key: String,
    /// Zenoh's explanation.
    pub reason: String,
}

impl fmt::Display for NetConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "zenoh configuration `{}`: {}", self.key, self.reason)
    }
}

impl std::error::Error for NetConfigError {}

fn json_str(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

fn json_list(items: &[String]) -> String {
    serde_json::Value::Array(
        items
            .iter()
            .map(|s| serde_json::Value::String(s.clone()))
            .collect(),
    )
    .to_string()
}

impl NetConfig {
    /// Peer mode on loopback: listen on `listen` and connect to each of `connect`.
    pub fn loopback_peer(listen: Option<String>, connect: Vec<String>) -> Self {
        Self {
            listen: listen.into_iter().collect(),
            connect,
            ..Self::default()
        }
    }

    /// The zenoh configuration these settings describe.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, NetConfigError> {
        let mut cfg = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| NetConfigError {
                key: path.display().to_string(),
                reason: e.to_string(),
            })?,
            None => zenoh::Config::default(),
        };
        let mut set = |key: &str, value: String| {
            cfg.insert_json5(key, &value).map_err(|e| NetConfigError {
                key: key.to_owned(),
                reason: e.to_string(),
            })
        };
        set(
            "mode",
            json_str(if self.client { "client" } else { "peer" }),
        )?;
        set("scouting/multicast/enabled", self.multicast.to_string())?;
        set("connect/endpoints", json_list(&self.connect))?;
        set("listen/endpoints", json_list(&self.listen))?;
        if self.low_latency {
            set("transport/unicast/lowlatency", "true".into())?;
            set("transport/unicast/qos/enabled", "false".into())?;
        }
        if let Some((user, password)) = &self.credentials {
            set("transport/auth/usrpwd/user", json_str(user))?;
            set("transport/auth/usrpwd/password", json_str(password))?;
        }
        if let Some(file) = &self.credentials_file {
            set(
                "transport/auth/usrpwd/dictionary_file",
                json_str(&file.display().to_string()),
            )?;
        }
        Ok(cfg)
    }

    /// Opens a session with these settings.
    pub fn open(&self) -> Result<zenoh::Session, NetConfigError> {
        use zenoh::Wait;
        let cfg = self.zenoh_config()?;
        zenoh::open(cfg).wait().map_err(|e| NetConfigError {
            key: "session".to_owned(),
            reason: e.to_string(),
        })
    }

    /// Opens a session listening on a fresh loopback port, with `make(endpoint)` giving
    /// the settings for a candidate endpoint; retries with another port when the open
    /// fails (a port found free can still be taken before zenoh binds it). Returns the
    /// session and the endpoint it listens on.
    pub fn open_on_free_loopback_port(
        make: impl Fn(String) -> NetConfig,
    ) -> Result<(zenoh::Session, String), NetConfigError> {
        const ATTEMPTS: usize = 5;
        let mut last = NetConfigError {
            key: "listen/endpoints".to_owned(),
            reason: "no attempt".to_owned(),
        };
        for _ in 0..ATTEMPTS {
            let port = free_loopback_port().map_err(|e| NetConfigError {
                key: "listen/endpoints".to_owned(),
                reason: format!("no free loopback port: {e}"),
            })?;
            let endpoint = format!("tcp/127.0.0.1:{port}");
            match make(endpoint.clone()).open() {
                Ok(s) => return Ok((s, endpoint)),
                Err(e) => last = e,
            }
        }
        Err(NetConfigError {
            key: last.key,
            reason: format!("{} (after {ATTEMPTS} ports)", last.reason),
        })
    }
}

/// The layout of zenoh's runtimes that portpilot processes use unless the environment's
/// `ZENOH_RUNTIME` says otherwise: the receive tasks run on the `net` runtime, whose
/// reactor owns the links' sockets.
///
/// By default zenoh reads a socket's readiness on `net` and wakes a separate `rx`
/// runtime to read and dispatch the message, so every received message costs one thread
/// wake-up more, and `rx`'s second worker is often woken as well to look for work. On a
/// host running a simulator and a dozen autopilots those wake-ups are most of a round
/// trip's CPU time. With the handover, the thread that sees the socket ready reads the
/// message and runs the subscriber's callback itself.
pub const ZENOH_RUNTIME: &str = "(rx: (handover: net))";

/// Applies [`ZENOH_RUNTIME`] unless `ZENOH_RUNTIME` is already set. Call it first thing
/// in `main`: zenoh reads the variable once, when it starts its first runtime.
#[allow(unsafe_code)] // std::env::set_var is unsafe: it races with other threads' reads
pub fn default_zenoh_runtime() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // SAFETY: called at the start of `main`, before the process has spawned any
        // thread, so no other thread can read or write the environment meanwhile.
        unsafe { std::env::set_var("ZENOH_RUNTIME", ZENOH_RUNTIME) };
    }
}

/// A TCP port on 127.0.0.1 that was free a moment ago (bound, then released), for tests
/// and SIL runs that must not collide with anything else on the host.
///
/// The port is drawn below the kernel's ephemeral range: the kernel never hands those
/// ports to outgoing connections, so between this call and the caller's own bind only
/// another listener choosing the same port could take it. Asking the kernel for port 0
/// instead would return an ephemeral port, which any process's next `connect` may grab.
/// Callers that bind the port themselves should still retry on `AddrInUse`
/// (see [`NetConfig::open_on_free_loopback_port`]).
pub fn free_loopback_port() -> std::io::Result<u16> {
    use std::hash::{BuildHasher, RandomState};
    const FLOOR: u16 = 10_000;
    let low = ephemeral_low().unwrap_or(32768);
    if low > FLOOR + 256 {
        // A randomly keyed hasher (fresh keys per process and per call) spreads the
        // candidates, so parallel callers rarely try the same port.
        let keys = RandomState::new();
        for i in 0..64u64 {
            let port = FLOOR + (keys.hash_one(i) % u64::from(low - FLOOR)) as u16;
            if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
                return Ok(port);
            }
        }
    }
    let l = std::net::TcpListener::bind(("127.0.0.1", 0))?;
    Ok(l.local_addr()?.port())
}

/// The first port of the kernel's ephemeral range, if the host says.
fn ephemeral_low() -> Option<u16> {
    let range = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range").ok()?;
    range.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_settings_reach_the_zenoh_config() {
        let n = NetConfig {
            credentials: Some(("sim".into(), "s3cret".into())),
            ..NetConfig::loopback_peer(
                Some("tcp/127.0.0.1:7999".into()),
                vec!["tcp/127.0.0.1:7998".into()],
            )
        };
        let cfg = n.zenoh_config().unwrap();
        let get = |k: &str| cfg.get_json(k).unwrap();
        assert_eq!(get("mode"), "\"peer\"");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("listen/endpoints"), "[\"tcp/127.0.0.1:7999\"]");
        assert_eq!(get("connect/endpoints"), "[\"tcp/127.0.0.1:7998\"]");
        assert_eq!(get("transport/auth/usrpwd/user"), "\"sim\"");
        assert_eq!(get("transport/unicast/lowlatency"), "false");
        assert_eq!(get("transport/unicast/qos/enabled"), "true");
        let low = NetConfig {
            low_latency: true,
            ..n
        };
        let cfg = low.zenoh_config().unwrap();
        assert_eq!(
            cfg.get_json("transport/unicast/lowlatency").unwrap(),
            "true"
        );
        assert_eq!(
            cfg.get_json("transport/unicast/qos/enabled").unwrap(),
            "false",
            "zenoh refuses low latency with QoS on"
        );
    }

    #[test]
    fn a_bad_endpoint_is_refused_with_its_key() {
        let n = NetConfig::loopback_peer(Some("nonsense".into()), vec![]);
        let e = n.zenoh_config().unwrap_err();
        assert_eq!(e.key, "listen/endpoints");
    }

    #[test]
    fn free_ports_avoid_the_ephemeral_range_and_a_taken_port_is_retried() {
        let low = ephemeral_low().unwrap_or(32768);
        for _ in 0..50 {
            let p = free_loopback_port().unwrap();
            assert!(p < low, "port {p} is in the ephemeral range from {low}");
            assert!(std::net::TcpListener::bind(("127.0.0.1", p)).is_ok());
        }
        // Zenoh fails to open when its listen port is taken: the retry depends on it.
        let held = std::net::TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let taken = format!("tcp/127.0.0.1:{}", held.local_addr().unwrap().port());
        let err = NetConfig::loopback_peer(Some(taken.clone()), vec![])
            .open()
            .expect_err("a session cannot listen on a port already bound");
        assert_eq!(err.key, "session");
        // The first candidate is the taken port, the next a free one.
        let tried = std::sync::Mutex::new(Vec::new());
        let (_s, ep) = NetConfig::open_on_free_loopback_port(|ep| {
            let mut t = tried.lock().unwrap();
            let ep = if t.is_empty() { taken.clone() } else { ep };
            t.push(ep.clone());
            NetConfig::loopback_peer(Some(ep), vec![])
        })
        .unwrap();
        let tried = tried.into_inner().unwrap();
        assert_eq!(tried.len(), 2, "{tried:?}");
        assert_eq!(tried[0], taken);
        assert_eq!(ep, tried[1]);
    }
}
