//! A per-thread memo of the newest projections: [`CurveTube::project`] is a pure function of
//! (tube, point), and a step may project the same true position twice (the world's
//! finishing-line test, then the metrics' d_t, when neither certificate of
//! [`super::CertifiedSkips`] spares the projection). The memo returns the very value computed
//! before for the same tube and the same bits of p, so results are bit-identical with or
//! without it.

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::Vector2;

use super::Projection;

/// Entries of the direct-mapped memo (a power of two; holds a step of 128+ robots).
const SLOTS: usize = 1024;

static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// A new tube identity (a clone keeps its tube's: the same geometry).
pub(super) fn new_id() -> u64 {
    NEXT_ID.fetch_add(1, Ordering::Relaxed)
}

/// One slot: tube identity 0 (never given out) marks an empty one.
#[derive(Clone, Copy)]
struct Entry {
    tube: u64,
    x: u64,
    y: u64,
    value: Projection,
}

thread_local! {
    /// Empty until the thread's first projection fills it with [`SLOTS`] empty entries.
    static MEMO: RefCell<Vec<Entry>> = const { RefCell::new(Vec::new()) };
}

fn slot(tube: u64, x: u64, y: u64) -> usize {
    let h = (x ^ y.rotate_left(29) ^ tube.rotate_left(47)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (h >> 54) as usize & (SLOTS - 1)
}

/// The projection of `p` on tube `tube`, computed by `f` unless this thread computed it last
/// time it filled the same slot.
#[inline]
pub(super) fn project(tube: u64, p: &Vector2<f64>, f: impl FnOnce() -> Projection) -> Projection {
    let (x, y) = (p.x.to_bits(), p.y.to_bits());
    let k = slot(tube, x, y);
    let hit = MEMO.with(|m| {
        let m = m.borrow();
        m.get(k).filter(|e| e.tube == tube && e.x == x && e.y == y).map(|e| e.value)
    });
    if let Some(v) = hit {
        return v;
    }
    let value = f();
    MEMO.with(|m| {
        let mut m = m.borrow_mut();
        if m.is_empty() {
            m.resize(SLOTS, Entry { tube: 0, x: 0, y: 0, value });
        }
        m[k] = Entry { tube, x, y, value };
    });
    value
}
