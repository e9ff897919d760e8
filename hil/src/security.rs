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
//! | ingress | declare subscriber | `portpilot/<i>/sensors`, `portpilot/<i>/mission` |
//! | ingress | query | `portpilot/<i>/mission` |
//! | ingress | liveliness token | `portpilot/<i>/alive` |
//! | egress | put | `portpilot/<i>/sensors`, `portpilot/<i>/mission` |
//! | egress | reply | `portpilot/<i>/mission` |
//! | egress | declare subscriber | `portpilot/*/cmd`, `portpilot/*/status` |
//! | egress | declare queryable | `portpilot/*/mission` |
//! | egress | declare liveliness subscriber, liveliness query | `portpilot/*/alive` |
//! | egress | liveliness token | `portpilot/sim/alive` |
//!
//! So only vessel i's autopilot can command vessel i, only the simulator publishes
//! sensor frames, only the simulator (the SIL's mission authority) gives missions, and
//! no vessel sees another's frames or missions. Anything else, including a correctly
//! authenticated vessel publishing another vessel's command or any mission, is dropped
//! by zenoh before it reaches the node's callbacks or another autopilot.
//!
//! | threat | what stops it |
//! |---|---|
//! | a peer without credentials joins | user/password at the simulator: no session |
//! | vessel j commands vessel i | the access list: vessel j's link may put only `portpilot/j/cmd` |
//! | a vessel or its compromised process changes a mission (its own or another's) | the access list: no link but the simulator's own may put on a mission key; the autopilot changes its mission only on a `Mission` message on its mission key |
//! | a replayed or forged sensor frame of another voyage | the autopilot drops frames tagged with another mission than its active one and counts them (`frames_foreign_mission`); they cannot restart its freshness checks or its policy |
//! | a delayed or replayed older mission | the autopilot refuses a mission with an older issue than its active one (`missions_refused`) |
//! | vessel j reads vessel i's frames or missions | the access list: vessel j may subscribe to its own keys only |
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
use std::sync::{Arc, Mutex, PoisonError};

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
        "id": "simulator_missions",
        "flows": ["egress"],
        "messages": ["declare_queryable"],
        "permission": "allow",
        "key_exprs": [keys::key_all(Topic::Mission)],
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
            "key_exprs": [keys::key(v, Topic::Sensors), keys::key(v, Topic::Mission)],
        }));
        rules.push(json!({
            "id": id("asks"),
            "flows": ["ingress"],
            "messages": ["query"],
            "permission": "allow",
            "key_exprs": [keys::key(v, Topic::Mission)],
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
        rules.push(json!({
            "id": id("mission"),
            "flows": ["egress"],
            "messages": ["put", "reply"],
            "permission": "allow",
            "key_exprs": [keys::key(v, Topic::Mission)],
        }));
        subjects.push(json!({ "id": id("link"), "usernames": [vessel_user(v)] }));
        policies.push(json!({
            "id": id("policy"),
            "subjects": [id("link")],
            "rules": [
                "simulator_declarations",
                "simulator_liveliness",
                "simulator_missions",
                "simulator_token",
                id("publishes"),
                id("subscribes"),
                id("asks"),
                id("alive"),
                id("sensors"),
                id("mission"),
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

/// The credentials and zenoh configuration files of one secured SIL run. They are
/// removed when the last clone of this value is dropped (with the directory, if the run
/// created it): credentials do not outlive their run.
#[derive(Debug, Clone)]
pub struct Security {
    /// Directory holding the files.
    pub dir: PathBuf,
    /// Number of vessels.
    pub vessels: u32,
    passwords: Vec<String>,
    created: Arc<Created>,
}

/// What a run wrote, removed on drop.
#[derive(Debug, Default)]
struct Created {
    files: Mutex<Vec<PathBuf>>,
    dir: Option<PathBuf>,
}

impl Drop for Created {
    fn drop(&mut self) {
        let files = self.files.get_mut().unwrap_or_else(PoisonError::into_inner);
        for f in files.iter() {
            let _ = std::fs::remove_file(f);
        }
        if let Some(d) = &self.dir {
            // Only if empty: never remove what the run did not write.
            let _ = std::fs::remove_dir(d);
        }
    }
}

/// Creates `path` with mode 0600 and writes `text`. Refuses a path that already exists
/// (`O_EXCL`: an existing file keeps its mode and contents, a planted one its owner) and
/// never follows a symbolic link (`O_NOFOLLOW`, and `O_EXCL` refuses even a dangling one).
fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .custom_flags(libc::O_NOFOLLOW)
        .mode(0o600)
        .open(path)
        .with_context(|| {
            format!(
                "cannot create {} (credential files are created afresh, never reused)",
                path.display()
            )
        })?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.sync_all()
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Makes `dir` ready for credentials: created with mode 0700 if absent (`true`), else
/// accepted only as a real directory (no symbolic link) owned by this user that nobody
/// else can enter.
fn private_dir(dir: &Path) -> anyhow::Result<bool> {
    use std::os::unix::fs::{DirBuilderExt, MetadataExt};
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => return Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(e).with_context(|| format!("cannot create {}", dir.display())),
    }
    let meta = std::fs::symlink_metadata(dir)
        .with_context(|| format!("cannot inspect {}", dir.display()))?;
    anyhow::ensure!(
        meta.file_type().is_dir(),
        "{} is not a directory (a symbolic link is refused too)",
        dir.display()
    );
    anyhow::ensure!(
        meta.uid() == own_uid()?,
        "{} belongs to another user",
        dir.display()
    );
    anyhow::ensure!(
        meta.mode() & 0o077 == 0,
        "{} is open to other users (mode {:o}); use a directory only you can enter",
        dir.display(),
        meta.mode() & 0o777
    );
    Ok(false)
}

/// This process's effective user id: the owner of its `/proc/self` directory.
fn own_uid() -> anyhow::Result<u32> {
    use std::os::unix::fs::MetadataExt;
    Ok(std::fs::metadata("/proc/self")
        .context("cannot read /proc/self to learn this process's user")?
        .uid())
}

impl Security {
    /// Fresh credentials for `vessels` autopilots, written (mode 0600, each file created
    /// afresh) to `dir`: the simulator's dictionary and configuration, and one
    /// configuration per vessel. `dir` is created (mode 0700) if absent; an existing one
    /// must be this user's and closed to others. Everything written is removed when the
    /// returned value (its last clone) is dropped.
    ///
    /// # Errors
    ///
    /// If `dir` is unsafe, a file exists already or cannot be written, or no randomness
    /// is available.
    pub fn generate(dir: &Path, vessels: u32) -> anyhow::Result<Self> {
        let made = private_dir(dir)?;
        let dir = dir
            .canonicalize()
            .with_context(|| format!("cannot resolve {}", dir.display()))?;
        let passwords = (0..vessels)
            .map(|_| fresh_password())
            .collect::<std::io::Result<Vec<_>>>()
            .context("no randomness for passwords")?;
        let s = Self {
            created: Arc::new(Created {
                files: Mutex::new(Vec::new()),
                dir: made.then(|| dir.clone()),
            }),
            dir,
            vessels,
            passwords,
        };
        let dict: String = (0..vessels)
            .map(|v| format!("{}:{}\n", vessel_user(v), s.passwords[v as usize]))
            .collect();
        s.write(&s.dictionary(), &dict)?;
        let sim = json!({
            "transport": { "auth": { "usrpwd": {
                "dictionary_file": s.dictionary().display().to_string(),
            } } },
            "scouting": { "gossip": { "enabled": false } },
            "access_control": simulator_acl(vessels),
        });
        s.write(&s.simulator_config(), &serde_json::to_string_pretty(&sim)?)?;
        for v in 0..vessels {
            s.write(
                &s.vessel_config(v),
                &serde_json::to_string_pretty(&s.vessel_json(v))?,
            )?;
        }
        Ok(s)
    }

    /// Writes one credential file and registers it for removal.
    fn write(&self, path: &Path, text: &str) -> anyhow::Result<()> {
        write_private(path, text)?;
        self.created
            .files
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .push(path.to_path_buf());
        Ok(())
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

    fn fresh(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pp-sec-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// Issue 19, item 7: `write_private` set mode 0600 only on files it created, so an
    /// existing file kept its mode (and got the passwords), and symbolic links were
    /// followed. Existing paths are refused and nothing is written through them.
    #[test]
    fn a_planted_file_or_link_is_refused_and_nothing_is_written_through_it() {
        use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
        let dir = fresh("planted");
        std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
        // A world-readable file where the dictionary goes.
        let dict = dir.join("dictionary.txt");
        std::fs::write(&dict, "").unwrap();
        std::fs::set_permissions(&dict, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = format!("{:#}", Security::generate(&dir, 2).unwrap_err());
        assert!(
            e.contains("dictionary.txt") && e.contains("never reused"),
            "{e}"
        );
        assert_eq!(
            std::fs::read_to_string(&dict).unwrap(),
            "",
            "nothing written"
        );
        // A link to a file elsewhere, and a dangling link.
        std::fs::remove_file(&dict).unwrap();
        let outside = fresh("outside-target");
        std::fs::write(&outside, "").unwrap();
        std::os::unix::fs::symlink(&outside, &dict).unwrap();
        assert!(Security::generate(&dir, 2).is_err());
        assert_eq!(std::fs::read_to_string(&outside).unwrap(), "");
        std::fs::remove_file(&dict).unwrap();
        std::os::unix::fs::symlink(dir.join("nowhere"), &dict).unwrap();
        assert!(Security::generate(&dir, 2).is_err());
        assert!(!dir.join("nowhere").exists());
        let _ = std::fs::remove_file(&outside);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_directory_others_can_enter_or_a_link_to_one_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = fresh("open");
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
        let e = format!("{:#}", Security::generate(&dir, 1).unwrap_err());
        assert!(e.contains("open to other users"), "{e}");
        let link = fresh("link");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        std::os::unix::fs::symlink(&dir, &link).unwrap();
        let e = format!("{:#}", Security::generate(&link, 1).unwrap_err());
        assert!(e.contains("not a directory"), "{e}");
        let _ = std::fs::remove_file(&link);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Issue 19, item 7: credential files outlived the run. They go when the last copy
    /// of the run's `Security` does, with the directory the run created; a directory the
    /// caller made stays (emptied of what the run wrote).
    #[test]
    fn the_credentials_are_removed_with_the_run() {
        let dir = fresh("cleanup");
        let s = Security::generate(&dir, 2).unwrap();
        let copy = s.clone();
        let files = [s.dictionary(), s.simulator_config(), s.vessel_config(1)];
        drop(s);
        assert!(files.iter().all(|f| f.exists()), "a clone still holds them");
        drop(copy);
        assert!(files.iter().all(|f| !f.exists()));
        assert!(!dir.exists(), "the directory the run created is gone");
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new().mode(0o700).create(&dir).unwrap();
        drop(Security::generate(&dir, 1).unwrap());
        assert!(dir.exists(), "the caller's directory stays");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
