//! Data-parallel loops over the machine's cores for the reference path (std threads only).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Number of worker threads: the available parallelism.
pub fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Calls `f(index, chunk)` for each `chunk_len`-long chunk of `data`, spread over all cores.
pub fn for_each_chunk<T: Send>(
    data: &mut [T],
    chunk_len: usize,
    f: impl Fn(usize, &mut [T]) + Sync,
) {
    let chunks: Vec<(usize, &mut [T])> = data.chunks_mut(chunk_len.max(1)).enumerate().collect();
    let queue = Mutex::new(chunks.into_iter());
    let workers = threads();
    let done = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let next = queue.lock().unwrap_or_else(|p| p.into_inner()).next();
                match next {
                    Some((i, chunk)) => {
                        f(i, chunk);
                        done.fetch_add(1, Ordering::Relaxed);
                    }
                    None => break,
                }
            });
        }
    });
}
