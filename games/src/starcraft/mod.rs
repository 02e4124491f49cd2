//! (to be written)

use crate::registry::Entry;

/// The registry entries of this family of games.
pub fn entries() -> Vec<Entry> {
    Vec::new()
}
