//! The guest's allocator: the standard one (dlmalloc), with every block 16-byte aligned.
//!
//! dlmalloc aligns to 8 bytes on wasm32. The observation the host copies in through
//! `cabi_realloc` is such a block, and a dot product over an 8-aligned vector splits every
//! fourth 16-byte load across two cache lines (an x86 split load, in the sandbox's compiled
//! code as natively). Aligning every block, not only large ones, measured fastest: ~0.1-0.3 µs
//! less per `act` of a 380-64-64-17 MLP than no change or than aligning only blocks of 256
//! bytes or more with a one-block cache in front of dlmalloc. Memory use (and so the memory
//! cap) is the same give or take a few bytes of padding per block.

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

// SAFETY: every call forwards to the system allocator with the widened layout, and a block is
// always freed or reallocated with the same widened layout it was allocated with (`widen` is
// a function of the caller's layout, which the caller passes unchanged).
unsafe impl GlobalAlloc for Align16 {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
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
