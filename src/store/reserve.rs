//! The embedded store's disk reserve: a file of `bytes` held beside the database while the
//! disk has room, given back the moment a write finds the disk full, so that the WAL
//! checkpoint (which must grow the database by the pages the WAL holds before the WAL can
//! be truncated) has space to finish and the store recovers without a restart.
//!
//! While the reserve is released the store refuses every write itself (507, without
//! touching SQLite), so that no submission, claim or settle takes the space the checkpoint
//! needs; readiness fails. It is taken again only when the disk holds twice its size (the
//! reserve, and as much again for writes): [`Reserve::rearm`] writes `2 × bytes` and cuts
//! the file to `bytes`, which proves the space without asking the file system (a free-space
//! figure would have to be trusted across quotas, reserved blocks and overlay layers).
//! The file's bytes are pseudo-random, so a compressing file system stores all of them.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering::SeqCst};

/// The reserve file's name in the store's directory.
pub const RESERVE_FILE: &str = "quadsim.reserve";

/// A disk reserve (see the module doc). `bytes == 0`: none, never released.
#[derive(Debug)]
pub(crate) struct Reserve {
    path: PathBuf,
    bytes: u64,
    released: AtomicBool,
    /// Held while the file is written: the readiness probe and the checkpointer may both
    /// try, and one's failed try must not remove the file the other just wrote.
    writing: std::sync::Mutex<()>,
}

impl Reserve {
    /// The reserve of the store in `dir`: taken at once when the disk has room, else
    /// started released (a store opened on a full disk refuses writes until space returns).
    pub(crate) fn open(dir: &Path, bytes: u64) -> Reserve {
        let reserve = Reserve {
            path: dir.join(RESERVE_FILE),
            bytes,
            released: AtomicBool::new(true),
            writing: std::sync::Mutex::new(()),
        };
        let held = std::fs::metadata(&reserve.path).is_ok_and(|m| m.len() == bytes);
        if bytes == 0 || held {
            reserve.released.store(false, SeqCst);
        } else if !reserve.rearm() {
            tracing::warn!(
                reserve_mib = bytes >> 20,
                "the disk has no room for the store's reserve: writes get 507 until space is freed"
            );
        }
        reserve
    }

    /// True while given back: the store then refuses writes.
    pub(crate) fn is_released(&self) -> bool {
        self.released.load(SeqCst)
    }

    /// Gives the space back (the disk is full); said once.
    pub(crate) fn release(&self) {
        if self.bytes == 0 || self.released.swap(true, SeqCst) {
            return;
        }
        match std::fs::remove_file(&self.path) {
            Ok(()) => tracing::warn!(
                reserve_mib = self.bytes >> 20,
                "the disk is full: the store's reserve is released for the WAL checkpoint; writes get 507 until space is freed"
            ),
            Err(e) => {
                tracing::warn!(error = %e, "the disk is full and the store's reserve cannot be removed")
            }
        }
    }

    /// Takes the reserve again if the disk holds twice its size; true when held after.
    pub(crate) fn rearm(&self) -> bool {
        if !self.is_released() {
            return true;
        }
        let Ok(_writing) = self.writing.try_lock() else {
            // Another try is under way: its answer is the one that counts.
            return false;
        };
        match self.write_twice_and_cut() {
            Ok(()) => {
                if self.released.swap(false, SeqCst) {
                    tracing::info!(
                        reserve_mib = self.bytes >> 20,
                        "space is back: the store's reserve is held again and writes are accepted"
                    );
                }
                true
            }
            Err(_) => {
                let _ = std::fs::remove_file(&self.path);
                false
            }
        }
    }

    fn write_twice_and_cut(&self) -> std::io::Result<()> {
        let mut f = std::fs::File::create(&self.path)?;
        // xorshift64: incompressible enough for any file system's compression, and cheap.
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut block = vec![0u8; 1 << 20];
        let mut left = 2 * self.bytes;
        while left > 0 {
            for word in block.chunks_exact_mut(8) {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                word.copy_from_slice(&x.to_le_bytes());
            }
            let n = usize::try_from(left.min(block.len() as u64)).unwrap_or(block.len());
            f.write_all(&block[..n])?;
            left -= n as u64;
        }
        // The blocks are allocated when written back, not when buffered: a full disk may
        // only say so here.
        f.sync_all()?;
        f.set_len(self.bytes)?;
        f.sync_all()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("quadsim-reserve-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_reserve_is_held_released_and_taken_again() {
        let d = dir("cycle");
        let r = Reserve::open(&d, 1 << 20);
        let file = d.join(RESERVE_FILE);
        assert!(!r.is_released());
        assert_eq!(std::fs::metadata(&file).unwrap().len(), 1 << 20);
        r.release();
        assert!(r.is_released());
        assert!(!file.exists());
        assert!(r.rearm());
        assert!(!r.is_released());
        assert_eq!(std::fs::metadata(&file).unwrap().len(), 1 << 20);
        // Opened again, the file already held is kept.
        assert!(!Reserve::open(&d, 1 << 20).is_released());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn no_reserve_is_never_released() {
        let d = dir("none");
        let r = Reserve::open(&d, 0);
        r.release();
        assert!(!r.is_released());
        assert!(!d.join(RESERVE_FILE).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
