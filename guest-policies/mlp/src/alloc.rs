//! The guest's allocator: the standard one (dlmalloc), with every block 16-byte aligned.
//!
//! dlmalloc aligns to 8 bytes on wasm32. The observation the host copies in through
//! `cabi_realloc` is such a block, and a dot product over an 8-aligned vector splits every
//! fourth 16-byte load across two cache lines (an x86 split load, in the sandbox's compiled
//! code as natively). Aligning every block, not only large ones, measured fastest: ~0.1-0.3 µs
//! less per `act` of a 380-64-64-17 MLP than no change or than aligning only blocks of 256
//! bytes or more with a one-block cache in front of dlmalloc. Memory use (and so the memory
//! cap) is the same give or take a few bytes of padding per block.
//!
//! In front of dlmalloc sits a one-block cache, [`keep`]: `act` keeps its observation's block
//! instead of freeing it, and the host's next `cabi_realloc` of the same size (the next
//! observation) gets it back without a `malloc` and a `free`, each a few calls and loops
//! through dlmalloc with a fuel or epoch check at every one. Measured with
//! `patrol bench runtime`: ~0.1 µs less per `act` of a 380-64-64-17 MLP in every mode.

use std::alloc::{GlobalAlloc, Layout, System};

struct Align16;

#[global_allocator]
static ALLOC: Align16 = Align16;

/// The same size with alignment at least 16. Cannot fail for a layout the caller may pass:
/// a size valid for a smaller power-of-two alignment, rounded up to 16, still fits `isize`
/// (Rust's allocation sizes are at most `isize::MAX` rounded down to the alignment; wasm32's
/// address space is far smaller).
fn widen(l: Layout) -> Layout {
    l.align_to(16).unwrap_or(l)
}

/// The kept block and the (widened) layout it was allocated with.
struct Spare(core::cell::Cell<Option<(*mut u8, Layout)>>);

// SAFETY: the guest is single-threaded (wasm32 without threads): the cell is never shared
// across threads.
unsafe impl Sync for Spare {}

static SPARE: Spare = Spare(core::cell::Cell::new(None));

/// Keeps the block `p`, allocated here with layout `l`, for the next allocation of the same
/// size; frees the block kept before.
///
/// # Safety
/// `p` was allocated by this allocator with layout `l`, and the caller does not use it after
/// this call.
pub(crate) unsafe fn keep(p: *mut u8, l: Layout) {
    if let Some((old, old_layout)) = SPARE.0.replace(Some((p, widen(l)))) {
        // SAFETY: the block kept before was allocated with `old_layout` and is kept no more.
        unsafe { System.dealloc(old, old_layout) }
    }
}

// SAFETY: every call forwards to the system allocator with the widened layout, and a block is
// always freed or reallocated with the same widened layout it was allocated with (`widen` is
// a function of the caller's layout, which the caller passes unchanged).
unsafe impl GlobalAlloc for Align16 {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if let Some((p, kept)) = SPARE.0.get()
            && kept == widen(l)
        {
            // Allocated with this layout widened: it is freed or reallocated with this layout,
            // widened, as any other block.
            SPARE.0.set(None);
            return p;
        }
        // SAFETY: see the impl.
        unsafe { System.alloc(widen(l)) }
    }

    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        // SAFETY: see the impl.
        unsafe { System.alloc_zeroed(widen(l)) }
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: see the impl.
        unsafe { System.dealloc(p, widen(l)) }
    }

    unsafe fn realloc(&self, p: *mut u8, l: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: see the impl; the new block has layout `widen(new_size, l.align())`, which
        // is `(new_size, widen(l).align())`.
        unsafe { System.realloc(p, widen(l), new_size) }
    }
}
