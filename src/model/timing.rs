//! Time spent in the nearest-codebook search, per thread: the search runs deep inside the
//! batched passes, so profilers of whole calls ([`crate::bench::speed`]) read it from here.

use std::cell::Cell;
use std::time::Instant;

thread_local! {
    static VQ_SEARCH: Cell<f64> = const { Cell::new(0.0) };
}

/// Seconds this thread has spent in nearest-codebook searches since the last [`reset`].
pub fn vq_search_seconds() -> f64 {
    VQ_SEARCH.with(Cell::get)
}

/// Starts the count again from zero.
pub fn reset() {
    VQ_SEARCH.with(|c| c.set(0.0));
}

/// Runs one search and adds its time to the count.
pub(crate) fn vq_search<R>(f: impl FnOnce() -> R) -> R {
    let t = Instant::now();
    let r = f();
    let dt = t.elapsed().as_secs_f64();
    VQ_SEARCH.with(|c| c.set(c.get() + dt));
    r
}
