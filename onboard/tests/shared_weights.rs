//! Co-hosted autopilots mapping one copy of their policy's packed weights
//! (`portpilot_onboard::shared_weights`): the outputs never change, the shared copy is a
//! sealed memory file nobody can write or truncate, and anything else is refused or
//! replaced.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use common::{Rng, pilot, random_obs, random_policy};
use portpilot_onboard::Autopilot;
use portpilot_onboard::shared_weights::{path_for, share};

/// The tests of this file run one at a time: a published link names a descriptor number
/// of this process, and a test running beside another could be handed the number the
/// other has just closed, so that a link meant to dangle would resolve.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn autopilot(seed: u64) -> Autopilot {
    pilot(&random_policy(128, 128, [128, 128], seed))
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

/// The address ranges at which this process maps the file `path` leads to (found by its
/// inode: a memory file has no path of its own in `/proc/self/maps`).
fn mapped_ranges(path: &Path) -> Vec<std::ops::Range<usize>> {
    let ino = std::fs::metadata(path).unwrap().ino().to_string();
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    maps.lines()
        .filter(|l| l.split_whitespace().nth(4) == Some(ino.as_str()) && l.contains("memfd:"))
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
    let _serial = serial();
    let d = fresh_dir("same");
    let (mut a, mut b, reference) = (autopilot(3), autopilot(3), autopilot(3));
    let pa = share(&mut a, &d).unwrap();
    let pb = share(&mut b, &d).unwrap();
    assert_eq!(pa, pb);
    assert_eq!(
        std::fs::read_dir(&d).unwrap().count(),
        1,
        "one link, no leftovers"
    );
    assert!(
        std::fs::symlink_metadata(&pa)
            .unwrap()
            .file_type()
            .is_symlink()
    );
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
fn a_file_that_is_not_the_policys_sealed_weights_is_refused() {
    let _serial = serial();
    let d = fresh_dir("tamper");
    let mut a = autopilot(5);
    let own = a.network().packed().as_ptr();
    let path = path_for(&d, a.network().packed());
    let bytes: Vec<u8> = a
        .network()
        .packed()
        .iter()
        .flat_map(|f| f.to_ne_bytes())
        .collect();
    // The right name, length and even content, read-only: a regular file is refused,
    // since its owner can make it writable again or truncate it under every mapping.
    std::fs::write(&path, &bytes).unwrap();
    set_mode(&path, 0o444);
    let e = share(&mut a, &d).unwrap_err();
    assert!(e.to_string().contains("not a sealed memory file"), "{e}");
    // A directory where the link should be.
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

/// Issue 19, item 8: the shared weights were a file of this user, so any process of the
/// same user could make it writable and edit the weights (changing every co-hosted
/// autopilot's outputs with no checksum or self-test), or truncate it and kill them all
/// with `SIGBUS`. The copy is a sealed memory file: writing and truncating it fail, for
/// its creator too, and the outputs stay bit for bit those of an unshared autopilot.
#[test]
fn no_process_can_change_or_truncate_the_shared_weights() {
    let _serial = serial();
    use std::io::{Seek, SeekFrom, Write};
    let d = fresh_dir("seal");
    let (mut a, reference) = (autopilot(8), autopilot(8));
    let path = share(&mut a, &d).unwrap();
    // Everything a process of the same user can try through the published link.
    let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o666));
    let mut f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.seek(SeekFrom::Start(64)).unwrap();
    let e = f.write_all(&[0xff; 64]).unwrap_err();
    assert_eq!(e.raw_os_error(), Some(libc_eperm()), "write: {e}");
    let e = f.set_len(0).unwrap_err();
    assert_eq!(e.raw_os_error(), Some(libc_eperm()), "truncate: {e}");
    let e = f.set_len(1 << 30).unwrap_err();
    assert_eq!(e.raw_os_error(), Some(libc_eperm()), "grow: {e}");
    drop(f);
    // A second autopilot attaches to the same, untouched copy.
    let mut b = autopilot(8);
    assert_eq!(share(&mut b, &d).unwrap(), path);
    assert_eq!(mapped_ranges(&path).len(), 2);
    let (mut na, mut nb, mut nr) = (
        a.network().clone(),
        b.network().clone(),
        reference.network().clone(),
    );
    let mut rng = Rng(12);
    for _ in 0..100 {
        let obs = random_obs(&mut rng);
        let (ma, va) = na.step(&obs);
        let (mb, vb) = nb.step(&obs);
        let (mr, vr) = nr.step(&obs);
        assert_eq!(ma.map(f32::to_bits), mr.map(f32::to_bits));
        assert_eq!(mb.map(f32::to_bits), mr.map(f32::to_bits));
        assert_eq!((va.to_bits(), vb.to_bits()), (vr.to_bits(), vr.to_bits()));
    }
    let _ = std::fs::remove_dir_all(&d);
}

/// A link to another policy's sealed copy under this policy's name (what a stale link
/// whose descriptor number was reused looks like) is mapped, compared and replaced by
/// the autopilot's own publication; the other policy's autopilot keeps its copy.
#[test]
fn a_link_to_other_weights_is_replaced_by_the_right_copy() {
    let _serial = serial();
    let d = fresh_dir("other");
    let mut a = autopilot(5);
    let path = path_for(&d, a.network().packed());
    let mut other = autopilot(6);
    let po = share(&mut other, &d).unwrap();
    let theirs = std::fs::read_link(&po).unwrap();
    std::os::unix::fs::symlink(&theirs, &path).unwrap();
    assert_eq!(share(&mut a, &d).unwrap(), path);
    assert_ne!(std::fs::read_link(&path).unwrap(), theirs);
    assert_eq!(mapped_ranges(&path).len(), 1);
    assert_eq!(mapped_ranges(&po).len(), 1);
    let reference = autopilot(5);
    let (mut na, mut nr) = (a.network().clone(), reference.network().clone());
    let obs = random_obs(&mut Rng(3));
    assert_eq!(
        na.step(&obs).0.map(f32::to_bits),
        nr.step(&obs).0.map(f32::to_bits)
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// `EPERM`, the error a sealed file gives to writes and size changes.
fn libc_eperm() -> i32 {
    1
}

/// A link left by an autopilot that has exited leads nowhere: the next autopilot
/// publishes its own copy in its place.
#[test]
fn a_link_left_by_an_exited_autopilot_is_replaced() {
    let _serial = serial();
    let d = fresh_dir("stale");
    let mut first = autopilot(9);
    let path = share(&mut first, &d).unwrap();
    drop(first);
    assert!(std::fs::metadata(&path).is_err(), "the link dangles");
    let mut next = autopilot(9);
    assert_eq!(share(&mut next, &d).unwrap(), path);
    assert_eq!(mapped_ranges(&path).len(), 1);
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1, "no leftovers");
    let _ = std::fs::remove_dir_all(&d);
}
