//! The on-disk compile cache: a guest that takes seconds to compile (Python, JavaScript) is
//! compiled once per engine and then deserialised in about a millisecond.
//!
//! Deserialising compiled code is `unsafe`: wasmtime runs the machine code it finds. So:
//! - the folder is made owner-only (mode 0700), and one the process cannot make so is refused;
//! - an artifact `<sha256>-<engine>.cwasm` is keyed by the guest's sha256 and the engine's
//!   compatibility hash (every setting that changes the code), so another guest or another
//!   mode never matches;
//! - beside it, `<…>.cwasm.sha256` records the artifact's own digest when it is written, and
//!   an artifact is used only if its bytes still hash to that record: a damaged or modified
//!   artifact (without its record rewritten) is deleted and the guest compiled again.
//!
//! What this does not stop: someone who can write into the owner-only folder can rewrite both
//! files. That person can already run code as this user.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use wasmtime::Engine;
use wasmtime::component::Component;

use crate::error::ConfigError;

pub(crate) struct CompileCache {
    dir: PathBuf,
    engine_key: String,
}

impl CompileCache {
    /// Opens (or creates) the cache folder, owner-only.
    pub fn open(dir: &Path, engine: &Engine) -> Result<CompileCache, ConfigError> {
        let fail = |what: &str, e: std::io::Error| {
            ConfigError::Engine(format!(
                "cannot use `{}` as the compile cache ({what}: {e}); give another folder or \
                 turn the cache off",
                dir.display()
            ))
        };
        let mut builder = std::fs::DirBuilder::new();
        builder.recursive(true);
        #[cfg(unix)]
        {
            use std::os::unix::fs::DirBuilderExt;
            builder.mode(0o700);
        }
        builder.create(dir).map_err(|e| fail("create it", e))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700))
                .map_err(|e| fail("make it owner-only", e))?;
        }
        let mut h = std::collections::hash_map::DefaultHasher::new();
        engine.precompile_compatibility_hash().hash(&mut h);
        Ok(CompileCache {
            dir: dir.to_path_buf(),
            engine_key: format!("{:016x}", h.finish()),
        })
    }

    fn paths(&self, bytes: &[u8]) -> (PathBuf, PathBuf) {
        let stem = format!("{}-{}", hex::encode(Sha256::digest(bytes)), self.engine_key);
        (
            self.dir.join(format!("{stem}.cwasm")),
            self.dir.join(format!("{stem}.cwasm.sha256")),
        )
    }

    /// The compiled form of `bytes`, if the cache holds an intact one.
    pub fn get(&self, engine: &Engine, bytes: &[u8]) -> Option<Component> {
        let (artifact, record) = self.paths(bytes);
        let recorded = std::fs::read_to_string(&record).ok()?;
        let compiled = std::fs::read(&artifact).ok()?;
        if hex::encode(Sha256::digest(&compiled)) != recorded.trim() {
            // Damaged or tampered with: never run it; the caller compiles afresh.
            let _ = std::fs::remove_file(&artifact);
            let _ = std::fs::remove_file(&record);
            return None;
        }
        // SAFETY: these bytes are exactly what `Component::serialize` wrote for an engine with
        // this compatibility hash (the key), as their digest, recorded at that time in the
        // owner-only folder, proves. wasmtime checks the header and engine settings again.
        unsafe { Component::deserialize(engine, &compiled) }.ok()
    }

    /// Stores the compiled form of `bytes`. A cache that cannot be written only costs time.
    pub fn put(&self, bytes: &[u8], component: &Component) {
        let Ok(serialized) = component.serialize() else {
            return;
        };
        let (artifact, record) = self.paths(bytes);
        let digest = hex::encode(Sha256::digest(&serialized));
        // The artifact first, then its record: a reader in between sees a mismatch and
        // compiles, never a record that vouches for other bytes.
        if write_atomically(&artifact, &serialized).is_ok() {
            let _ = write_atomically(&record, digest.as_bytes());
        }
    }
}

/// Writes `path` through a temporary name in the same folder and a rename.
fn write_atomically(path: &Path, data: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!(
        "tmp{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::write(&tmp, data)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}
