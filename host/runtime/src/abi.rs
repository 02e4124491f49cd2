//! The guest's exports as typed functions whose answers are bounded *while they are lifted*:
//! each list or string a guest returns arrives as a pointer and a length into its memory, and
//! the lift reads that length and refuses (or, for text, cuts) anything longer than this
//! call's [`Budget`] before it copies a byte. A guest that returns lists aliasing tens of MiB
//! of its memory costs the host nothing but the check, whatever the thread count.
//!
//! The bound has to sit inside the lift: wasmtime runs a guest's post-return function (which
//! frees what the answer points at) as soon as the answer is lifted, so a lazy
//! `WasmList`/`WasmStr` read afterwards would read freed memory. [`Floats`], [`Layers`] and
//! [`Text`] implement wasmtime's `Lift` by reading (pointer, length) as the canonical ABI lays
//! them out, checking the length, and then delegating to wasmtime's own `Vec`/`String` lift.
//! That uses the items wasmtime exports for its derive macros (`__internal`), which it does
//! not keep stable across major versions: the workspace's caret requirement on wasmtime 51
//! keeps them fixed, and the sandbox tests (`aliasing_lists_are_refused_without_being_copied`)
//! fail if they change.
//!
//! The argument types are the ones `bindgen!` generates from `wit/policy.wit`; the result
//! types are mirrored here field for field (with WIT names), and wasmtime checks both against
//! the guest's own types when an instance is made, so a guest with other types is refused.

use std::cell::Cell;

use wasmtime::AsContextMut;
use wasmtime::ValRaw;
use wasmtime::component::__internal::{CanonicalAbiInfo, InstanceType, InterfaceType, LiftContext};
use wasmtime::component::{
    Component, ComponentExportIndex, ComponentType, Func, Instance as WasmInstance, Lift, TypedFunc,
};

use crate::bindings::exports::patrol::policy::{agent as wit, trainable as wtr};

/// How long each kind of list or string in one answer may be.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Budget {
    /// Values in any one list of floats.
    pub floats: usize,
    /// Layers in a layout.
    pub layers: usize,
    /// Bytes of any one string kept (longer text is cut; its full length is recorded).
    pub text: usize,
}

thread_local! {
    // Zero until a call sets it: a lift outside `with_budget` takes no list at all.
    static BUDGET: Cell<Budget> = const { Cell::new(Budget { floats: 0, layers: 0, text: 0 }) };
}

/// Runs `f` (a guest call) with `budget` bounding what its answer's lift may copy.
pub(crate) fn with_budget<R>(budget: Budget, f: impl FnOnce() -> R) -> R {
    let old = BUDGET.replace(budget);
    let r = f();
    BUDGET.set(old);
    r
}

/// A list longer than the call's budget; the error a lift fails with.
#[derive(Debug)]
pub(crate) struct TooLong {
    pub what: &'static str,
    pub len: usize,
    pub max: usize,
}

impl std::fmt::Display for TooLong {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "a list of {} {}, more than the {} this answer may hold",
            self.len, self.what, self.max
        )
    }
}

impl std::error::Error for TooLong {}

/// (pointer, length) of a list or string, flat (two core values) or in memory (two u32).
fn pair_from_flat(src: &[ValRaw; 2]) -> (usize, usize) {
    (src[0].get_u32() as usize, src[1].get_u32() as usize)
}

fn pair_from_memory(bytes: &[u8]) -> (usize, usize) {
    let word = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes")) as usize;
    (word(0), word(4))
}

/// A list type whose lift checks its length against one field of the [`Budget`] first.
macro_rules! bounded_list {
    ($name:ident, $elem:ty, $field:ident, $what:literal) => {
        #[doc = concat!("A `list` of ", $what, ", bounded by `Budget::", stringify!($field), "`.")]
        pub(crate) struct $name(pub Vec<$elem>);

        // SAFETY: the same ABI and type check as `Vec<$elem>`, which this wraps.
        unsafe impl ComponentType for $name {
            type Lower = [ValRaw; 2];
            const ABI: CanonicalAbiInfo = CanonicalAbiInfo::POINTER_PAIR;
            fn typecheck(ty: &InterfaceType, types: &InstanceType<'_>) -> wasmtime::Result<()> {
                <Vec<$elem> as ComponentType>::typecheck(ty, types)
            }
        }

        // SAFETY: delegates to `Vec<$elem>`'s lift once the length is known to be in budget.
        unsafe impl Lift for $name {
            fn linear_lift_from_flat(
                cx: &mut LiftContext<'_>,
                ty: InterfaceType,
                src: &Self::Lower,
            ) -> wasmtime::Result<Self> {
                check(pair_from_flat(src).1, BUDGET.get().$field, $what)?;
                <Vec<$elem> as Lift>::linear_lift_from_flat(cx, ty, src).map($name)
            }

            fn linear_lift_from_memory(
                cx: &mut LiftContext<'_>,
                ty: InterfaceType,
                bytes: &[u8],
            ) -> wasmtime::Result<Self> {
                check(pair_from_memory(bytes).1, BUDGET.get().$field, $what)?;
                <Vec<$elem> as Lift>::linear_lift_from_memory(cx, ty, bytes).map($name)
            }
        }
    };
}

fn check(len: usize, max: usize, what: &'static str) -> wasmtime::Result<()> {
    if len > max {
        return Err(wasmtime::Error::new(TooLong { what, len, max }));
    }
    Ok(())
}

bounded_list!(Floats, f32, floats, "values");
bounded_list!(Layers, wtr::Layer, layers, "layers");

/// A `string`, of which at most `Budget::text` bytes are copied; `len` is its full length
/// (in the guest's code units).
pub(crate) struct Text {
    pub text: String,
    pub len: usize,
}

// SAFETY: the same ABI and type check as `String`.
unsafe impl ComponentType for Text {
    type Lower = [ValRaw; 2];
    const ABI: CanonicalAbiInfo = CanonicalAbiInfo::POINTER_PAIR;
    fn typecheck(ty: &InterfaceType, types: &InstanceType<'_>) -> wasmtime::Result<()> {
        <String as ComponentType>::typecheck(ty, types)
    }
}

/// The bit compact-UTF-16 strings set in their length.
const UTF16_TAG: usize = 1 << 31;

impl Text {
    /// Within budget: wasmtime's own lift (validation, any encoding). Over it: the first
    /// `max` bytes, read as UTF-8 with replacement characters, never the rest.
    fn lift(
        cx: &mut LiftContext<'_>,
        (ptr, len): (usize, usize),
        full: impl FnOnce(&mut LiftContext<'_>) -> wasmtime::Result<String>,
    ) -> wasmtime::Result<Text> {
        let max = BUDGET.get().text;
        let units = len & !UTF16_TAG;
        if units <= max {
            return Ok(Text {
                text: full(cx)?,
                len: units,
            });
        }
        let memory = cx.memory();
        let Some(prefix) = ptr.checked_add(max).and_then(|end| memory.get(ptr..end)) else {
            wasmtime::bail!("string pointer/length out of bounds of memory");
        };
        Ok(Text {
            text: String::from_utf8_lossy(prefix).into_owned(),
            len: units,
        })
    }
}

// SAFETY: delegates to `String`'s lift, or reads a bounds-checked prefix of the memory.
unsafe impl Lift for Text {
    fn linear_lift_from_flat(
        cx: &mut LiftContext<'_>,
        ty: InterfaceType,
        src: &Self::Lower,
    ) -> wasmtime::Result<Self> {
        Text::lift(cx, pair_from_flat(src), |cx| {
            <String as Lift>::linear_lift_from_flat(cx, ty, src)
        })
    }

    fn linear_lift_from_memory(
        cx: &mut LiftContext<'_>,
        ty: InterfaceType,
        bytes: &[u8],
    ) -> wasmtime::Result<Self> {
        Text::lift(cx, pair_from_memory(bytes), |cx| {
            <String as Lift>::linear_lift_from_memory(cx, ty, bytes)
        })
    }
}

/// `box-space` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(record)]
pub(crate) struct RawBox {
    pub low: Floats,
    pub high: Floats,
}

/// `action-space` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(variant)]
pub(crate) enum RawActionSpace {
    #[component(name = "discrete")]
    Discrete(u32),
    #[component(name = "box")]
    Box(RawBox),
}

/// `spec` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(record)]
pub(crate) struct RawSpec {
    pub name: Text,
    #[component(name = "obs-size")]
    pub obs_size: u32,
    #[component(name = "action-space")]
    pub action_space: RawActionSpace,
}

/// `gaussian` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(record)]
pub(crate) struct RawGaussian {
    pub mean: Floats,
    #[component(name = "log-std")]
    pub log_std: Floats,
}

/// `action` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(variant)]
pub(crate) enum RawAction {
    #[component(name = "discrete")]
    Discrete(u32),
    #[component(name = "box")]
    Box(Floats),
}

/// `distribution` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(variant)]
pub(crate) enum RawDistribution {
    #[component(name = "categorical")]
    Categorical(Floats),
    #[component(name = "gaussian")]
    Gaussian(RawGaussian),
    #[component(name = "exact")]
    Exact(RawAction),
}

/// `head` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(variant)]
pub(crate) enum RawHead {
    #[component(name = "categorical")]
    Categorical(u32),
    #[component(name = "gaussian")]
    Gaussian(RawBox),
}

/// `layout` as a guest returns it.
#[derive(ComponentType, Lift)]
#[component(record)]
pub(crate) struct RawLayout {
    #[component(name = "obs-size")]
    pub obs_size: u32,
    pub layers: Layers,
    pub head: RawHead,
    #[component(name = "obs-normalization")]
    pub obs_normalization: bool,
    #[component(name = "obs-clip")]
    pub obs_clip: f32,
}

/// A `result<_, string>` as a guest returns it.
pub(crate) type RawResult = Result<(), Text>;

type DescribeFn = TypedFunc<(), (RawSpec,)>;
type FitFn<'a> = TypedFunc<(u32, &'a wit::ActionSpace), (RawResult,)>;
type ResetFn = TypedFunc<(u64,), ()>;
type ActFn<'a> = TypedFunc<(&'a [f32],), (RawDistribution,)>;
type ObserveFn<'a> = TypedFunc<(f32, Option<&'a wit::Action>, bool), ()>;
type GetLayoutFn = TypedFunc<(), (RawLayout,)>;
type ConfigureFn<'a> = TypedFunc<(&'a str, &'a wtr::Layout), (RawResult,)>;
type ParamsFn = TypedFunc<(), (Floats,)>;
type SetParamsFn<'a> = TypedFunc<(&'a [f32],), (RawResult,)>;

/// Where each export is in a compiled component; found once per guest.
#[derive(Clone)]
pub(crate) struct ExportIndices {
    describe: ComponentExportIndex,
    fit: ComponentExportIndex,
    reset: ComponentExportIndex,
    act: ComponentExportIndex,
    observe: ComponentExportIndex,
    trainable: Option<TrainableIndices>,
}

#[derive(Clone)]
struct TrainableIndices {
    get_layout: ComponentExportIndex,
    configure: ComponentExportIndex,
    params: ComponentExportIndex,
    set_params: ComponentExportIndex,
}

fn lookup(
    component: &Component,
    interface: &ComponentExportIndex,
    iface_name: &str,
    name: &str,
) -> Result<ComponentExportIndex, String> {
    component
        .get_export_index(Some(interface), name)
        .ok_or_else(|| format!("its `{iface_name}` has no function `{name}`"))
}

impl ExportIndices {
    /// Finds every function of the contract; `trainable` is the trainable interface's index
    /// when the guest exports it.
    pub fn new(
        component: &Component,
        agent: &ComponentExportIndex,
        trainable: Option<&ComponentExportIndex>,
    ) -> Result<ExportIndices, String> {
        let a = |n| lookup(component, agent, crate::AGENT_INTERFACE, n);
        let trainable = match trainable {
            Some(t) => {
                let f = |n| lookup(component, t, crate::TRAINABLE_INTERFACE, n);
                Some(TrainableIndices {
                    get_layout: f("get-layout")?,
                    configure: f("configure")?,
                    params: f("params")?,
                    set_params: f("set-params")?,
                })
            }
            None => None,
        };
        Ok(ExportIndices {
            describe: a("describe")?,
            fit: a("fit")?,
            reset: a("reset")?,
            act: a("act")?,
            observe: a("observe")?,
            trainable,
        })
    }

    pub fn is_trainable(&self) -> bool {
        self.trainable.is_some()
    }

    /// The functions of one instance, each checked against the contract's types: an export
    /// of another type is an error naming it.
    pub fn load(
        &self,
        mut store: impl AsContextMut,
        instance: &WasmInstance,
    ) -> Result<Exports, String> {
        let mut store = store.as_context_mut();
        macro_rules! typed {
            ($idx:expr, $ty:ty, $name:literal) => {
                instance
                    .get_typed_func::<<$ty as Sig>::P, <$ty as Sig>::R>(&mut store, $idx)
                    .map(|f| *f.func())
                    .map_err(|e| {
                        format!(
                            "its function `{}` has other types than the contract's: {e:#}",
                            $name
                        )
                    })?
            };
        }
        let trainable = match &self.trainable {
            Some(t) => Some(TrainableFuncs {
                get_layout: typed!(&t.get_layout, GetLayoutFn, "get-layout"),
                configure: typed!(&t.configure, ConfigureFn<'_>, "configure"),
                params: typed!(&t.params, ParamsFn, "params"),
                set_params: typed!(&t.set_params, SetParamsFn<'_>, "set-params"),
            }),
            None => None,
        };
        Ok(Exports {
            describe: typed!(&self.describe, DescribeFn, "describe"),
            fit: typed!(&self.fit, FitFn<'_>, "fit"),
            reset: typed!(&self.reset, ResetFn, "reset"),
            act: typed!(&self.act, ActFn<'_>, "act"),
            observe: typed!(&self.observe, ObserveFn<'_>, "observe"),
            trainable,
        })
    }
}

/// The parameter and result types of a typed function, so `typed!` can name them.
trait Sig {
    type P;
    type R;
}
impl<P, R> Sig for TypedFunc<P, R> {
    type P = P;
    type R = R;
}

#[derive(Clone, Copy)]
struct TrainableFuncs {
    get_layout: Func,
    configure: Func,
    params: Func,
    set_params: Func,
}

/// One instance's exports, type-checked when they were loaded.
#[derive(Clone, Copy)]
pub(crate) struct Exports {
    describe: Func,
    fit: Func,
    reset: Func,
    act: Func,
    observe: Func,
    trainable: Option<TrainableFuncs>,
}

// SAFETY (every `new_unchecked` below): each `Func` was type-checked against exactly this
// signature by `get_typed_func` in `ExportIndices::load` (the same pattern `bindgen!` uses).
impl Exports {
    pub fn is_trainable(&self) -> bool {
        self.trainable.is_some()
    }

    pub fn describe(&self) -> DescribeFn {
        unsafe { TypedFunc::new_unchecked(self.describe) }
    }

    pub fn fit<'a>(&self) -> FitFn<'a> {
        unsafe { TypedFunc::new_unchecked(self.fit) }
    }

    pub fn reset(&self) -> ResetFn {
        unsafe { TypedFunc::new_unchecked(self.reset) }
    }

    pub fn act<'a>(&self) -> ActFn<'a> {
        unsafe { TypedFunc::new_unchecked(self.act) }
    }

    pub fn observe<'a>(&self) -> ObserveFn<'a> {
        unsafe { TypedFunc::new_unchecked(self.observe) }
    }

    pub fn get_layout(&self) -> Option<GetLayoutFn> {
        self.trainable
            .map(|t| unsafe { TypedFunc::new_unchecked(t.get_layout) })
    }

    pub fn configure<'a>(&self) -> Option<ConfigureFn<'a>> {
        self.trainable
            .map(|t| unsafe { TypedFunc::new_unchecked(t.configure) })
    }

    pub fn params(&self) -> Option<ParamsFn> {
        self.trainable
            .map(|t| unsafe { TypedFunc::new_unchecked(t.params) })
    }

    pub fn set_params<'a>(&self) -> Option<SetParamsFn<'a>> {
        self.trainable
            .map(|t| unsafe { TypedFunc::new_unchecked(t.set_params) })
    }
}
