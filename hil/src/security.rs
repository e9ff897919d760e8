//! Security of the SIL network: zenoh user/password authentication plus an access-control
//! list on the simulator node.
//!
//! # Threat model and what enforces what
//!
//! The simulator node is the only process that listens; every autopilot connects to it.
//! zenoh's user/password authentication runs on the accepting side, so the simulator
//! checks every connecting peer against a dictionary of `vessel<i>:<password>` lines
//! (one fresh 128-bit password per vessel per run) and a peer without valid credentials
//! never gets a session. The simulator then knows each link's user name, and its access
//! list (default `deny`) lets a link authenticated as `vessel<i>` do exactly this:
//!
//! | flow at the simulator | message | key |
//! |---|---|---|
//! | ingress | put | `portpilot/<i>/cmd`, `portpilot/<i>/status` |
//! | ingress | declare subscriber | `portpilot/<i>/sensors` |
//! | ingress | liveliness token | `portpilot/<i>/alive` |
//! | egress | put | `portpilot/<i>/sensors` |
//! | egress | declare subscriber | `portpilot/*/cmd`, `portpilot/*/status` |
//! | egress | declare liveliness subscriber, liveliness query | `portpilot/*/alive` |
//! | egress | liveliness token | `portpilot/sim/alive` |
//!
//! So only vessel i's autopilot can command vessel i, only the simulator publishes
//! sensor frames, and no vessel sees another's frames. Anything else, including a
//! correctly authenticated vessel publishing another vessel's command, is dropped by
//! zenoh before it reaches the node's callbacks.
//!
//! The autopilots listen nowhere and run with gossip scouting off, so the only link an
//! autopilot has is the one it opened to the configured endpoint: no other peer can
//! reach it. (The autopilot does not authenticate the simulator: user/password is
//! one-way in zenoh. A vessel network that must also authenticate its source uses TLS
//! with client and server certificates, which the same `--zenoh-config` file carries.)

use anyhow::Context;
use portpilot_protocol::keys::{self, Topic};
use serde_json::{Value, json};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The user name of vessel `v`'s autopilot.
pub fn vessel_user(v: u32) -> String {
    format!("vessel{v}")
}

/// A 128-bit random password in hex, from the operating system's randomness.
///
/// # Errors
///
/// If `/dev/urandom` cannot be read.
pub fn fresh_password() -> std::io::Result<String> {
    let mut b = [0u8; 16];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut b)?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// The access-control section of the simulator's zenoh configuration for `vessels`
/// autopilots (the table in the module documentation).
pub fn simulator_acl(vessels: u32) -> Value {
    let mut rules = vec![json!({
        "id": "simulator_declarations",
        "flows": ["egress"],
        "messages": ["declare_subscriber"],
        "permission": "allow",
        "key_exprs": [keys::key_all(Topic::Cmd), keys::key_all(Topic::Status)],
    })];
    rules.push(json!({
        "id": "simulator_liveliness",
        "flows": ["egress"],
        "messages": ["declare_liveliness_subscriber", "liveliness_query"],
        "permission": "allow",
        "key_exprs": [keys::key_all(Topic::Alive)],
    }));
    rules.push(json!({
        "id": "simulator_token",
        "flows": ["egress"],
        "messages": ["liveliness_token"],
        "permission": "allow",
        "key_exprs": [keys::SIM_ALIVE],
    }));
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for v in 0..vessels {
        let id = |what: &str| format!("vessel{v}_{what}");
        rules.push(json!({
            "id": id("publishes"),
            "flows": ["ingress"],
            "messages": ["put"],
            "permission": "allow",
            "key_exprs": [keys::key(v, Topic::Cmd), keys::key(v, Topic::Status)],
        }));
        rules.push(json!({
            "id": id("subscribes"),
            "flows": ["ingress"],
            "messages": ["declare_subscriber"],
            "permission": "allow",
            "key_exprs": [keys::key(v, Topic::Sensors)],
        }));
        rules.push(json!({
            "id": id("alive"),
            "flows": ["ingress"],
            "messages": ["liveliness_token"],
            "permission": "allow",
            "key_exprs": [keys::key(v, Topic::Alive)],
        }));
        rules.push(json!({
            "id": id("sensors"),
            "flows": ["egress"],
            "messages": ["put"],
            "permission": "allow",
            "key_exprs": [keys::key(v, Topic::Sensors)],
        }));
        subjects.push(json!({ "id": id("link"), "usernames": [vessel_user(v)] }));
        policies.push(json!({
            "id": id("policy"),
            "subjects": [id("link")],
            "rules": [
                "simulator_declarations",
                "simulator_liveliness",
                "simulator_token",
                id("publishes"),
                id("subscribes"),
                id("alive"),
                id("sensors"),
            ],
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The credentials and zenoh configuration files of one secured SIL run.
#[derive(Debug, Clone)]
pub struct Security {
    /// Directory holding the files.
    pub dir: PathBuf,
    /// Number of vessels.
    pub vessels: u32,
    passwords: Vec<String>,
}

fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("cannot create {}", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

impl Security {
    /// Fresh credentials for `vessels` autopilots, written (mode 0600) to `dir`: the
    /// simulator's dictionary and configuration, and one configuration per vessel.
    ///
    /// # Errors
    ///
    /// If a file cannot be written or no randomness is available.
    pub fn generate(dir: &Path, vessels: u32) -> anyhow::Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let dir = dir
            .canonicalize()
            .with_context(|| format!("cannot resolve {}", dir.display()))?;
        let passwords = (0..vessels)
            .map(|_| fresh_password())
            .collect::<std::io::Result<Vec<_>>>()
            .context("no randomness for passwords")?;
        let s = Self {
            dir,
            vessels,
            passwords,
        };
        let dict: String = (0..vessels)
            .map(|v| format!("{}:{}\n", vessel_user(v), s.passwords[v as usize]))
            .collect();
        write_private(&s.dictionary(), &dict)?;
        let sim = json!({
            "transport": { "auth": { "usrpwd": {
                "dictionary_file": s.dictionary().display().to_string(),
            } } },
            "scouting": { "gossip": { "enabled": false } },
            "access_control": simulator_acl(vessels),
        });
        write_private(&s.simulator_config(), &serde_json::to_string_pretty(&sim)?)?;
        for v in 0..vessels {
            write_private(
                &s.vessel_config(v),
                &serde_json::to_string_pretty(&s.vessel_json(v))?,
            )?;
        }
        Ok(s)
    }

    fn vessel_json(&self, v: u32) -> Value {
        json!({
            "transport": { "auth": { "usrpwd": {
                "user": vessel_user(v),
                "password": self.passwords[v as usize],
            } } },
            "scouting": { "gossip": { "enabled": false } },
        })
    }

    /// The `user:password` dictionary the simulator checks peers against.
    pub fn dictionary(&self) -> PathBuf {
        self.dir.join("dictionary.txt")
    }

    /// The simulator node's zenoh configuration (dictionary and access list).
    pub fn simulator_config(&self) -> PathBuf {
        self.dir.join("simulator.json5")
    }

    /// Vessel `v`'s autopilot configuration (its credentials).
    pub fn vessel_config(&self, v: u32) -> PathBuf {
        self.dir.join(format!("vessel{v}.json5"))
    }

    /// Vessel `v`'s user name and password.
    pub fn credentials(&self, v: u32) -> Option<(String, String)> {
        self.passwords
            .get(v as usize)
            .map(|p| (vessel_user(v), p.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_access_list_is_accepted_by_zenoh_and_names_every_vessel() {
        let dir = std::env::temp_dir().join(format!("pp-sec-{}", std::process::id()));
        let s = Security::generate(&dir, 3).expect("generate");
        let cfg = zenoh::Config::from_file(s.simulator_config()).expect("simulator config");
        let acl = cfg.get_json("access_control").expect("acl");
        for v in 0..3 {
            assert!(acl.contains(&format!("\"vessel{v}\"")), "{acl}");
            assert!(acl.contains(&format!("portpilot/{v}/cmd")), "{acl}");
        }
        assert!(acl.contains("\"deny\""));
        zenoh::Config::from_file(s.vessel_config(2)).expect("vessel config");
        let dict = std::fs::read_to_string(s.dictionary()).expect("dictionary");
        assert_eq!(dict.lines().count(), 3);
        let (u, p) = s.credentials(1).expect("vessel 1");
        assert!(dict.contains(&format!("{u}:{p}")));
        assert_eq!(p.len(), 32);
        assert_ne!(s.credentials(0), s.credentials(1));
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(s.dictionary())
            .expect("meta")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
