//! The numerics' threads: a rayon pool of [`crate::threads`] workers, built once per thread count and
//! kept for the process. A scene's velocity evaluation forks and joins a few dozen times (every phase
//! of the particle-mesh sums, the near corrections, the wall's local corrections); a thread spawned per
//! fork cost more than the work it was given on a 2-core machine (docs/benchmarks.md).
//!
//! Every helper hands each item to one worker and returns the results in item order, so that a result
//! computed item by item does not depend on the thread count.

use std::sync::{Arc, Mutex, OnceLock};

use rayon::prelude::*;
use rayon::ThreadPool;

/// The pools built so far, by thread count.
type Pools = Mutex<Vec<(usize, Arc<ThreadPool>)>>;

/// The pool of `threads` workers.
fn pool(threads: usize) -> Arc<ThreadPool> {
    static POOLS: OnceLock<Pools> = OnceLock::new();
    let mut pools = POOLS
        .get_or_init(|| Mutex::new(Vec::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(n, _)| *n == threads) {
        return Arc::clone(p);
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("hemoflux-numerics-{i}"))
            .build()
            .expect("the numerics' thread pool starts"),
    );
    pools.push((threads, Arc::clone(&p)));
    p
}

/// `work(index, item)` for every item, on a pool of `threads` workers (in this thread for one
/// worker or one item), the results in item order. A panic in `work` is passed on.
pub(crate) fn map_with<I: Send, R: Send>(
    threads: usize,
    items: Vec<I>,
    work: impl Fn(usize, I) -> R + Sync + Send,
) -> Vec<R> {
    if threads <= 1 || items.len() <= 1 {
        return items
            .into_iter()
            .enumerate()
            .map(|(i, x)| work(i, x))
            .collect();
    }
    pool(threads).install(|| {
        items
            .into_par_iter()
            .enumerate()
            .map(|(i, x)| work(i, x))
            .collect()
    })
}

/// `work` with the pool of `threads` workers as rayon's current pool (so that the joins inside it,
/// faer's among them, use those workers), or in this thread for one worker.
pub(crate) fn install<R: Send>(threads: usize, work: impl FnOnce() -> R + Send) -> R {
    if threads <= 1 {
        return work();
    }
    pool(threads).install(work)
}

/// [`map_with`] on [`crate::threads`] workers.
pub(crate) fn map<I: Send, R: Send>(
    items: Vec<I>,
    work: impl Fn(usize, I) -> R + Sync + Send,
) -> Vec<R> {
    map_with(crate::threads().get(), items, work)
}
