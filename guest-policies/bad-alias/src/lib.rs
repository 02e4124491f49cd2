//! `patrol_bad_alias`: `act` answers with lists that each alias 60 MiB of its memory. A test
//! guest (world `adversary`): it describes itself as obs 1 over a box of dimension 1 (after
//! `fit`, whatever it was offered), and `act` returns a Gaussian whose mean and log-std are
//! both the same 15,728,640 floats (for a discrete side, logits of that length). A host that
//! copies before it checks lengths copies 120 MiB per call.
//!
//! `act` is exported by hand, against the canonical ABI (as the MLP guest's is), so that the
//! two lists can point at one buffer: the return area holds the case (`u8` at 0) and the
//! lists as (pointer, length) at 4/8 and 12/16.

use std::cell::RefCell;

use exports::patrol::policy::agent::{Action, ActionSpace, BoxSpace, Distribution, Guest, Spec};

wit_bindgen::generate!({ path: "../../wit", world: "adversary", skip: ["act"] });

const LEN: usize = 15 << 20;

thread_local! {
    static SPEC: RefCell<(u32, ActionSpace)> = RefCell::new((
        1,
        ActionSpace::Box(BoxSpace { low: vec![-1.0], high: vec![1.0] }),
    ));
    static BIG: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

#[repr(C, align(4))]
struct RetArea([u8; 20]);

static mut RET_AREA: RetArea = RetArea([0; 20]);

/// # Safety
/// Called by the component's canonical lift only, with a block of `len` floats from
/// `cabi_realloc` that this call now owns.
#[unsafe(export_name = "patrol:policy/agent@0.1.0#act")]
unsafe extern "C" fn export_act(obs: *mut f32, len: usize) -> *mut u8 {
    #[cfg(target_arch = "wasm32")]
    wit_bindgen::rt::run_ctors_once();
    // SAFETY: the caller's contract.
    drop(unsafe { Vec::from_raw_parts(obs, len, len) });
    let ptr = BIG.with_borrow_mut(|b| {
        if b.is_empty() {
            *b = vec![0.0; LEN];
        }
        b.as_ptr()
    });
    let gaussian = SPEC.with_borrow(|(_, s)| matches!(s, ActionSpace::Box(_)));
    let ret = (&raw mut RET_AREA).cast::<u8>();
    // SAFETY: offsets 0..20 of the 20-byte, 4-aligned return area, which only this uses.
    unsafe {
        ret.write(u8::from(gaussian));
        for offset in [4, 12] {
            ret.add(offset).cast::<*const f32>().write(ptr);
            ret.add(offset + 4).cast::<usize>().write(LEN);
        }
    }
    ret
}

struct Bad;

impl Guest for Bad {
    fn describe() -> Spec {
        SPEC.with_borrow(|(obs_size, space)| Spec {
            name: "bad-alias".into(),
            obs_size: *obs_size,
            action_space: space.clone(),
        })
    }

    fn fit(obs_size: u32, space: ActionSpace) -> Result<(), String> {
        SPEC.set((obs_size, space));
        Ok(())
    }

    fn reset(_seed: u64) {}

    fn observe(_reward: f32, _opponent_action: Option<Action>, _done: bool) {}
}

export!(Bad);

// `Distribution` is the type the hand-written `act` returns.
#[allow(dead_code)]
fn _returns(_: Distribution) {}
