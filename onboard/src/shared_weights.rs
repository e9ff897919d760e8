//! One copy of a policy's packed weights for every autopilot process of a host.
//!
//! A SIL run, or a mothership computer, hosts one autopilot process per vessel, all
//! running the same policy. Each packs its own copy of the weights (about 0.7 MB for
//! the default network), so at 10 Hz every tick finds its copy evicted by the other
//! processes and reads it back from the last-level cache. Caches are tagged by physical
//! address: if the processes map one file instead, the ticks that share a core share one
//! cached copy. [`share`] does that:
//!
//! 1. the packed floats are written, once per host, to
//!    `DIR/portpilot-weights-<FNV-1a 64 of the bytes>-<byte length>.f32` (written to a
//!    private temporary name, then hard-linked into place, so a reader never sees a
//!    partial file and the first writer's file stays);
//! 2. the file is opened read-only and must be a regular file owned by this user and
//!    writable by nobody else, with the expected length;
//! 3. it is mapped read-only and shared, and its floats replace the network's own only if
//!    they are the same bit for bit ([`crate::lstm::Network::share_packed`]), so sharing
//!    can never change an output: the determinism contract holds either way.
//!
//! Every failure is an error that names the step and leaves the autopilot on its own
//! copy. `DIR` should be a memory file system (`/dev/shm`); the files are not removed
//! (one per policy, the size of its weights), unless the caller owns the directory.

#![allow(unsafe_code)] // std has no memory-mapping API: mmap, munmap and fstat

use std::fmt;
use std::io::Write;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::autopilot::Autopilot;
use crate::lstm::PackedWeights;

/// Why the weights could not be shared.
#[derive(Debug)]
pub enum ShareError {
    /// Writing the file failed.
    Write(PathBuf, std::io::Error),
    /// Opening or inspecting the file failed.
    Open(PathBuf, std::io::Error),
    /// The file is not safe to map: the reason.
    Unsafe(PathBuf, &'static str),
    /// `mmap` refused.
    Map(PathBuf, std::io::Error),
    /// The mapped floats differ from the policy's.
    Mismatch(PathBuf),
}

impl fmt::Display for ShareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Write(p, e) => write!(f, "cannot write shared weights {}: {e}", p.display()),
            Self::Open(p, e) => write!(f, "cannot open shared weights {}: {e}", p.display()),
            Self::Unsafe(p, why) => write!(f, "shared weights {} refused: {why}", p.display()),
            Self::Map(p, e) => write!(f, "cannot map shared weights {}: {e}", p.display()),
            Self::Mismatch(p) => write!(
                f,
                "shared weights {} differ from the policy's; kept the own copy",
                p.display()
            ),
        }
    }
}

impl std::error::Error for ShareError {}

/// A read-only shared mapping of a weights file.
#[derive(Debug)]
pub struct MappedWeights {
    ptr: *const f32,
    floats: usize,
}

// SAFETY: the mapping is read-only (`PROT_READ`) for its whole life and unmapped only on
// drop, so references to its floats may be shared and sent between threads.
unsafe impl Send for MappedWeights {}
// SAFETY: as above.
unsafe impl Sync for MappedWeights {}

impl PackedWeights for MappedWeights {
    fn floats(&self) -> &[f32] {
        // SAFETY: `ptr` is a live, page-aligned mapping of `floats` f32s (checked at
        // construction), read-only and unmapped only in `drop`.
        unsafe { std::slice::from_raw_parts(self.ptr, self.floats) }
    }
}

impl Drop for MappedWeights {
    fn drop(&mut self) {
        // SAFETY: `ptr` and the length are those `mmap` returned; no reference outlives
        // `self`.
        unsafe {
            libc::munmap(self.ptr.cast_mut().cast(), self.floats * size_of::<f32>());
        }
    }
}

/// FNV-1a, 64 bits: a file name for the content (equality is checked bit for bit after
/// mapping, so a collision costs sharing, never correctness).
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The file name for these floats in `dir`.
pub fn path_for(dir: &Path, floats: &[f32]) -> PathBuf {
    path_for_bytes(dir, &to_bytes(floats))
}

fn path_for_bytes(dir: &Path, bytes: &[u8]) -> PathBuf {
    dir.join(format!(
        "portpilot-weights-{:016x}-{}.f32",
        fnv1a64(bytes),
        bytes.len()
    ))
}

fn to_bytes(floats: &[f32]) -> Vec<u8> {
    floats.iter().flat_map(|f| f.to_ne_bytes()).collect()
}

/// Makes sure `path` holds `bytes`, written by this process if it does not exist yet.
fn publish(path: &Path, bytes: &[u8]) -> Result<(), ShareError> {
    if path.exists() {
        return Ok(());
    }
    let tmp = path.with_extension(format!("{}.tmp", std::process::id()));
    let err = |e| ShareError::Write(path.to_path_buf(), e);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o444)
        .open(&tmp)
        .map_err(err)?;
    let written = f.write_all(bytes);
    drop(f);
    // A hard link never replaces an existing file: the first writer's file stays, and
    // no reader can see it before it is complete.
    let linked = written.and_then(|()| match std::fs::hard_link(&tmp, path) {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        r => r,
    });
    let _ = std::fs::remove_file(&tmp);
    linked.map_err(err)
}

/// Maps `path`, which must hold exactly `len` bytes, after the ownership checks.
fn map(path: &Path, len: usize) -> Result<MappedWeights, ShareError> {
    let f = std::fs::File::open(path).map_err(|e| ShareError::Open(path.to_path_buf(), e))?;
    let meta = f
        .metadata()
        .map_err(|e| ShareError::Open(path.to_path_buf(), e))?;
    let refuse = |why| Err(ShareError::Unsafe(path.to_path_buf(), why));
    if !meta.is_file() {
        return refuse("not a regular file");
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    if meta.uid() != unsafe { libc::geteuid() } {
        return refuse("owned by another user");
    }
    if meta.mode() & 0o222 != 0 {
        return refuse("writable");
    }
    if meta.len() != len as u64 || len == 0 || !len.is_multiple_of(size_of::<f32>()) {
        return refuse("wrong length");
    }
    use std::os::fd::AsRawFd;
    // SAFETY: a fresh read-only shared mapping of an open file; the result is checked.
    let ptr = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            len,
            libc::PROT_READ,
            libc::MAP_SHARED,
            f.as_raw_fd(),
            0,
        )
    };
    if ptr == libc::MAP_FAILED {
        return Err(ShareError::Map(
            path.to_path_buf(),
            std::io::Error::last_os_error(),
        ));
    }
    // The mapping stays valid after the descriptor is closed (when `f` drops).
    Ok(MappedWeights {
        ptr: ptr.cast_const().cast(),
        floats: len / size_of::<f32>(),
    })
}

/// Shares `autopilot`'s packed weights through a file in `dir` (see the module docs);
/// the file's path.
///
/// # Errors
///
/// [`ShareError`] naming the step that failed; the autopilot keeps its own copy.
pub fn share(autopilot: &mut Autopilot, dir: &Path) -> Result<PathBuf, ShareError> {
    let floats = autopilot.network().packed();
    let bytes = to_bytes(floats);
    let path = path_for_bytes(dir, &bytes);
    publish(&path, &bytes)?;
    let mapped = map(&path, bytes.len())?;
    autopilot
        .share_packed_weights(Arc::new(mapped))
        .map_err(|_| ShareError::Mismatch(path.clone()))?;
    Ok(path)
}
