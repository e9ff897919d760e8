//! One copy of a policy's packed weights for every autopilot process of a host.
//!
//! A SIL run, or a mothership computer, hosts one autopilot process per vessel, all
//! running the same policy. Each packs its own copy of the weights (about 0.7 MB for
//! the default network), so at 10 Hz every tick finds its copy evicted by the other
//! processes and reads it back from the last-level cache. Caches are tagged by physical
//! address: if the processes map one copy instead, the ticks that share a core share one
//! cached copy. [`share`] does that, and no process can change or shrink that copy:
//!
//! 1. the first autopilot writes the packed floats into a **sealed memory file**
//!    (`memfd_create` with `F_SEAL_WRITE | F_SEAL_SHRINK | F_SEAL_GROW | F_SEAL_SEAL`):
//!    from then on nobody, its creator included, can write, truncate, grow it or lift
//!    the seals. It publishes it as `DIR/portpilot-weights-<FNV-1a 64 of the bytes>-<byte
//!    length>.f32`, a symbolic link to its own `/proc/<pid>/fd/<n>` (made under a
//!    private name and renamed into place, which also replaces a link left by an
//!    autopilot that has exited);
//! 2. a later autopilot opens that link read-only and uses only a memory file owned by
//!    this user, carrying all four seals, of the expected length. A regular file there
//!    (whose owner can always make it writable again, or truncate it under every
//!    mapping, which kills the readers with `SIGBUS`) is refused; a link that leads to
//!    no such copy (its publisher has exited) is replaced by this autopilot's own
//!    publication;
//! 3. the file is mapped read-only and shared, and its floats replace the network's own
//!    only if they are the same bit for bit ([`crate::lstm::Network::share_packed`],
//!    else the autopilot publishes its own copy): checked once at attach, and immutable
//!    afterwards by the seals, so sharing can never change an output and the
//!    determinism contract holds either way.
//!
//! Every failure is an error that names the step and leaves the autopilot on its own
//! copy. `DIR` holds only links; the memory goes with the last process that maps it.

#![allow(unsafe_code)] // std has no memory-mapping or sealing API: memfd_create, fcntl, mmap, munmap

use std::fmt;
use std::io::Write;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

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

/// A read-only shared mapping of a sealed weights file.
#[derive(Debug)]
pub struct MappedWeights {
    ptr: *const f32,
    floats: usize,
    /// The publisher's descriptor, kept open while it maps the file, so that its
    /// `/proc/<pid>/fd/<n>` link stays valid for the autopilots that attach later.
    _published: Option<OwnedFd>,
}

// SAFETY: the mapping is read-only (`PROT_READ`) for its whole life, of a file sealed
// against writes and size changes, and unmapped only on drop, so references to its
// floats may be shared and sent between threads.
unsafe impl Send for MappedWeights {}
// SAFETY: as above.
unsafe impl Sync for MappedWeights {}

impl PackedWeights for MappedWeights {
    fn floats(&self) -> &[f32] {
        // SAFETY: `ptr` is a live, page-aligned mapping of `floats` f32s (checked at
        // construction), read-only, of a file that cannot shrink, and unmapped only in
        // `drop`.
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

/// The link name for these floats in `dir`.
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

/// The seals a shared weights file must carry.
const SEALS: libc::c_int =
    libc::F_SEAL_WRITE | libc::F_SEAL_SHRINK | libc::F_SEAL_GROW | libc::F_SEAL_SEAL;

/// A new memory file holding `bytes`, sealed with [`SEALS`].
fn sealed_memfd(path: &Path, bytes: &[u8]) -> Result<OwnedFd, ShareError> {
    let err = |e| ShareError::Write(path.to_path_buf(), e);
    let name = std::ffi::CString::new("portpilot-weights")
        .map_err(|_| err(std::io::Error::other("bad memfd name")))?;
    // SAFETY: a valid NUL-terminated name; the result is checked.
    let fd =
        unsafe { libc::memfd_create(name.as_ptr(), libc::MFD_CLOEXEC | libc::MFD_ALLOW_SEALING) };
    if fd < 0 {
        return Err(err(std::io::Error::last_os_error()));
    }
    // SAFETY: `fd` is a fresh descriptor that nothing else owns.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    let mut f = std::fs::File::from(fd);
    f.write_all(bytes).map_err(err)?;
    // SAFETY: fcntl on an open descriptor with an integer argument; checked.
    if unsafe { libc::fcntl(f.as_raw_fd(), libc::F_ADD_SEALS, SEALS) } != 0 {
        return Err(err(std::io::Error::last_os_error()));
    }
    Ok(OwnedFd::from(f))
}

/// The seals `fd` carries (an error for a file that supports none: not a memory file).
fn seals_of(fd: &impl AsRawFd) -> std::io::Result<libc::c_int> {
    // SAFETY: fcntl on an open descriptor, no argument; checked.
    let s = unsafe { libc::fcntl(fd.as_raw_fd(), libc::F_GET_SEALS) };
    if s < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(s)
    }
}

/// Maps `len` bytes of `fd` read-only and shared.
fn map_fd(path: &Path, fd: &impl AsRawFd, len: usize) -> Result<MappedWeights, ShareError> {
    // SAFETY: a fresh read-only shared mapping of an open file; the result is checked.
    let ptr = unsafe {
        libc::mmap(
            std::ptr::null_mut(),
            len,
            libc::PROT_READ,
            libc::MAP_SHARED,
            fd.as_raw_fd(),
            0,
        )
    };
    if ptr == libc::MAP_FAILED {
        return Err(ShareError::Map(
            path.to_path_buf(),
            std::io::Error::last_os_error(),
        ));
    }
    // The mapping stays valid after the descriptor is closed.
    Ok(MappedWeights {
        ptr: ptr.cast_const().cast(),
        floats: len / size_of::<f32>(),
        _published: None,
    })
}

/// Opens the published file at `path` and maps it after the checks of step 2. `None`
/// when nothing is there, or a link that leads to no usable copy: its publisher has
/// exited (the link dangles, or its descriptor number now names another file). Anything
/// else at `path` that is not a sealed copy is refused.
fn attach(path: &Path, len: usize) -> Result<Option<MappedWeights>, ShareError> {
    let link = match std::fs::symlink_metadata(path) {
        Ok(m) => m.file_type().is_symlink(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ShareError::Open(path.to_path_buf(), e)),
    };
    let f = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if link && e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(ShareError::Open(path.to_path_buf(), e)),
    };
    let meta = f
        .metadata()
        .map_err(|e| ShareError::Open(path.to_path_buf(), e))?;
    let why = if !meta.is_file() {
        Some("not a regular file")
    } else if meta.uid() != {
        // SAFETY: geteuid has no preconditions and cannot fail.
        unsafe { libc::geteuid() }
    } {
        Some("owned by another user")
    } else if !seals_of(&f).is_ok_and(|s| s & SEALS == SEALS) {
        Some("not a sealed memory file (it could be changed or truncated)")
    } else if meta.len() != len as u64 || len == 0 || !len.is_multiple_of(size_of::<f32>()) {
        Some("wrong length")
    } else {
        None
    };
    match why {
        None => map_fd(path, &f, len).map(Some),
        Some(_) if link => Ok(None),
        Some(why) => Err(ShareError::Unsafe(path.to_path_buf(), why)),
    }
}

/// Writes `bytes` into a sealed memory file, maps it, and links it at `path`.
fn publish(path: &Path, bytes: &[u8]) -> Result<MappedWeights, ShareError> {
    let fd = sealed_memfd(path, bytes)?;
    let err = |e| ShareError::Write(path.to_path_buf(), e);
    let target = format!("/proc/{}/fd/{}", std::process::id(), fd.as_raw_fd());
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let tmp = path.with_extension(format!(
        "{}.{}.link",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    ));
    std::os::unix::fs::symlink(&target, &tmp).map_err(err)?;
    // Atomic: a reader sees the old link or the new one, never none.
    if let Err(e) = std::fs::rename(&tmp, path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(e));
    }
    let mut mapped = map_fd(path, &fd, bytes.len())?;
    mapped._published = Some(fd);
    Ok(mapped)
}

/// Shares `autopilot`'s packed weights through `dir` (see the module docs): attaches to
/// the copy another autopilot published there, or publishes its own; the link's path.
///
/// # Errors
///
/// [`ShareError`] naming the step that failed; the autopilot keeps its own copy.
pub fn share(autopilot: &mut Autopilot, dir: &Path) -> Result<PathBuf, ShareError> {
    let floats = autopilot.network().packed();
    let bytes = to_bytes(floats);
    let path = path_for_bytes(dir, &bytes);
    // A sealed copy of other weights under this name (a stale link whose descriptor
    // number was reused, or a name collision) is passed over: the right one is
    // published in its place.
    if let Some(m) = attach(&path, bytes.len())?
        && autopilot.share_packed_weights(Arc::new(m)).is_ok()
    {
        return Ok(path);
    }
    let mapped = publish(&path, &bytes)?;
    autopilot
        .share_packed_weights(Arc::new(mapped))
        .map_err(|_| ShareError::Mismatch(path.clone()))?;
    Ok(path)
}
