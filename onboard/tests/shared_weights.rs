//! Co-hosted autopilots mapping one copy of their policy's packed weights
//! (`portpilot_onboard::shared_weights`): the outputs never change, and a file that is
//! not exactly the policy's weights, or that others could write, is refused.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use common::{Rng, config, random_obs, random_policy};
use portpilot_onboard::Autopilot;
use portpilot_onboard::shared_weights::{ShareError, path_for, share};

fn autopilot(seed: u64) -> Autopilot {
    Autopilot::from_policy(&random_policy(128, 128, [128, 128], seed), config()).unwrap()
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pp-share-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn set_mode(path: &Path, mode: u32) {
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// The address ranges at which this process maps `path`.
fn mapped_ranges(path: &Path) -> Vec<std::ops::Range<usize>> {
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    let name = path.to_str().unwrap();
    maps.lines()
        .filter(|l| l.ends_with(name))
        .map(|l| {
            let (lo, hi) = l
                .split_whitespace()
                .next()
                .unwrap()
                .split_once('-')
                .unwrap();
            let hex = |s| usize::from_str_radix(s, 16).unwrap();
            hex(lo)..hex(hi)
        })
        .collect()
}

#[test]
fn autopilots_of_one_policy_map_one_file_and_keep_their_outputs() {
    let d = fresh_dir("same");
    let (mut a, mut b, reference) = (autopilot(3), autopilot(3), autopilot(3));
    let pa = share(&mut a, &d).unwrap();
    let pb = share(&mut b, &d).unwrap();
    assert_eq!(pa, pb);
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "one file, no leftovers"
    );
    assert_eq!(std::fs::metadata(&pa).unwrap().mode() & 0o777, 0o444);
    // Both read a mapping of that file; an unshared autopilot keeps its own allocation.
    let mapped = mapped_ranges(&pa);
    let inside = |ap: &Autopilot| {
        let p = ap.network().packed().as_ptr() as usize;
        mapped.iter().any(|r| r.contains(&p))
    };
    assert_eq!(mapped.len(), 2, "{mapped:x?}");
    assert!(inside(&a) && inside(&b) && !inside(&reference));
    // Every output stays the same, bit for bit.
    let (mut na, mut nr) = (a.network().clone(), reference.network().clone());
    let mut rng = Rng(11);
    for _ in 0..200 {
        let obs = random_obs(&mut rng);
        let (ma, va) = na.step(&obs);
        let (mr, vr) = nr.step(&obs);
        assert_eq!(ma.map(f32::to_bits), mr.map(f32::to_bits));
        assert_eq!(va.to_bits(), vr.to_bits());
    }
    // Another policy gets its own file.
    let mut c = autopilot(4);
    assert_ne!(share(&mut c, &d).unwrap(), pa);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_file_that_is_not_the_policys_weights_is_refused() {
    let d = fresh_dir("tamper");
    let mut a = autopilot(5);
    let own = a.network().packed().as_ptr();
    let path = path_for(&d, a.network().packed());
    let len = std::mem::size_of_val(a.network().packed());
    // The right name and length, read-only, other content: mapped, compared, refused.
    std::fs::write(&path, vec![0u8; len]).unwrap();
    set_mode(&path, 0o444);
    let e = share(&mut a, &d).unwrap_err();
    assert!(matches!(e, ShareError::Mismatch(_)), "{e}");
    // Writable: refused before it is mapped.
    set_mode(&path, 0o664);
    let e = share(&mut a, &d).unwrap_err();
    assert!(e.to_string().contains("writable"), "{e}");
    // Short: refused.
    std::fs::write(&path, [0u8; 8]).unwrap();
    set_mode(&path, 0o444);
    let e = share(&mut a, &d).unwrap_err();
    assert!(e.to_string().contains("wrong length"), "{e}");
    // A directory where the file should be.
    std::fs::remove_file(&path).unwrap();
    std::fs::create_dir(&path).unwrap();
    let e = share(&mut a, &d).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
    // Every refusal kept the autopilot's own copy.
    assert_eq!(a.network().packed().as_ptr(), own);
    // A missing directory is an error that names the file.
    let e = share(&mut a, &d.join("missing")).unwrap_err();
    assert!(e.to_string().contains("missing"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}
