//! The one work queue of l2m: items `0..n` handed out to a fixed set of
//! workers, each owning its state (a simulator, a copy of the models), and
//! their results delivered in index order on the calling thread, so a run's
//! output does not depend on the number of workers.
//!
//! Episode evaluation, map evaluation and data collection run on it. It is
//! not a rayon pool on purpose: each worker is one OS thread that keeps its
//! state across items, and with a single worker everything runs on the
//! calling thread, so the CPU kernels' own thread pool sees the same caller
//! as in a serial run.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// Runs `work(state, i)` for every `i` in `0..n`, one thread per entry of
/// `states`, and calls `sink(i, result)` for `i = 0, 1, …` in order on the
/// calling thread. Workers run at most `4 x workers` items ahead of the
/// sink. When `sink` returns an error no further item is started and the
/// error is returned once the running items have finished. Returns the
/// number of items delivered (`n`, or 0 when `states` is empty).
pub fn run_ordered<S, T, E, W, K>(
    n: usize,
    states: Vec<S>,
    work: W,
    mut sink: K,
) -> Result<usize, E>
where
    S: Send,
    T: Send,
    W: Fn(&mut S, usize) -> T + Sync,
    K: FnMut(usize, T) -> Result<(), E>,
{
    let workers = states.len().min(n);
    if workers == 0 {
        return Ok(0);
    }
    let mut states = states;
    if workers == 1 {
        let s = &mut states[0];
        for i in 0..n {
            sink(i, work(s, i))?;
        }
        return Ok(n);
    }
    let next = AtomicUsize::new(0);
    let delivered = AtomicUsize::new(0);
    let abort = AtomicBool::new(false);
    let max_ahead = 4 * workers;
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::sync_channel::<(usize, T)>(2 * workers);
        for mut state in states.into_iter().take(workers) {
            let tx = tx.clone();
            let (next, delivered, abort, work) = (&next, &delivered, &abort, &work);
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= n {
                        break;
                    }
                    while i >= delivered.load(Ordering::SeqCst) + max_ahead
                        && !abort.load(Ordering::SeqCst)
                    {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                    if abort.load(Ordering::SeqCst) {
                        break;
                    }
                    let t = work(&mut state, i);
                    if tx.send((i, t)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut pending: BTreeMap<usize, T> = BTreeMap::new();
        let mut want = 0usize;
        for (i, t) in rx.iter() {
            pending.insert(i, t);
            while let Some(t) = pending.remove(&want) {
                if let Err(e) = sink(want, t) {
                    abort.store(true, Ordering::SeqCst);
                    // Dropping the receiver releases workers blocked on send.
                    drop(rx);
                    return Err(e);
                }
                want += 1;
                delivered.store(want, Ordering::SeqCst);
            }
        }
        Ok(want)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_arrive_in_order_whatever_the_workers() {
        for workers in [1, 2, 3, 8] {
            let mut got = Vec::new();
            let n = run_ordered(
                50,
                vec![0usize; workers],
                |count, i| {
                    *count += 1;
                    // Later items finish first.
                    std::thread::sleep(Duration::from_micros(((50 - i) * 20) as u64));
                    i * i
                },
                |i, v| {
                    got.push((i, v));
                    Ok::<_, ()>(())
                },
            )
            .unwrap();
            assert_eq!(n, 50);
            assert_eq!(got, (0..50).map(|i| (i, i * i)).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_sink_error_stops_the_run() {
        let started = AtomicUsize::new(0);
        let r = run_ordered(
            10_000,
            vec![(); 2],
            |_, i| {
                started.fetch_add(1, Ordering::SeqCst);
                i
            },
            |i, _| {
                if i == 5 {
                    Err(format!("item {i}"))
                } else {
                    Ok(())
                }
            },
        );
        assert_eq!(r, Err("item 5".to_string()));
        assert!(
            started.load(Ordering::SeqCst) < 100,
            "the workers kept going"
        );
    }

    #[test]
    fn no_workers_or_no_items_run_nothing() {
        let r = run_ordered(3, Vec::<()>::new(), |_, i| i, |_, _| Err::<(), _>("called"));
        assert_eq!(r, Ok(0));
        let r = run_ordered(0, vec![(); 2], |_, i| i, |_, _| Err::<(), _>("called"));
        assert_eq!(r, Ok(0));
    }
}
