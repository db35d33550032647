//! Work items run `jobs` at a time, each on a thread of its own, each with a deadline: an
//! item still running past its deadline is reported as timed out and abandoned (its
//! thread is left to itself and ends with the process), so that one item that hangs
//! cannot hold up the rest. Rust cannot stop a thread from outside; abandoning it is
//! the one way that does not depend on the item's code checking a flag.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// A running item: its deadline, its abandoned flag, its thread.
type Running = (
    Option<Instant>,
    Arc<AtomicBool>,
    std::thread::JoinHandle<()>,
);

/// How an item ended.
#[derive(Debug)]
pub(crate) enum Ended<T> {
    Done(T),
    /// Still running at its deadline; its `abandoned` flag is set.
    TimedOut,
    /// No thread could be started for it.
    NoThread(std::io::Error),
}

/// Runs `work(i, abandoned)` for every `i < count`, at most `jobs` at once, and calls
/// `ended(i, how)` on the calling thread as each ends (in the order they end). An item
/// past `deadline(i)` (taken when it starts) ends as [`Ended::TimedOut`] and its
/// `abandoned` flag is set: the work should check it before any lasting effect, such
/// as writing its output. A late result of an abandoned item is dropped.
pub(crate) fn run_with_deadlines<T, W>(
    count: usize,
    jobs: usize,
    deadline: impl Fn(usize) -> Option<Instant>,
    work: Arc<W>,
    mut ended: impl FnMut(usize, Ended<T>),
) where
    T: Send + 'static,
    W: Fn(usize, &AtomicBool) -> T + Send + Sync + 'static,
{
    let jobs = jobs.max(1);
    let (sender, receiver) = mpsc::channel::<(usize, T)>();
    // By item: its deadline, its flag, and its thread (joined when its result is in, so
    // that no more than `jobs` threads are alive with their thread-local buffers; a
    // matrix product keeps one per thread, of twice the L3 size).
    let mut running: HashMap<usize, Running> = HashMap::new();
    let mut next = 0;
    while next < count || !running.is_empty() {
        while running.len() < jobs && next < count {
            let index = next;
            next += 1;
            let abandoned = Arc::new(AtomicBool::new(false));
            let (work, sender, flag) = (Arc::clone(&work), sender.clone(), Arc::clone(&abandoned));
            let spawned = std::thread::Builder::new()
                .name(format!("beco-item-{index}"))
                .spawn(move || {
                    let result = work(index, &flag);
                    let _ = sender.send((index, result));
                });
            match spawned {
                Ok(thread) => {
                    running.insert(index, (deadline(index), abandoned, thread));
                }
                Err(e) => ended(index, Ended::NoThread(e)),
            }
        }
        if running.is_empty() {
            continue;
        }
        let wait = running
            .values()
            .filter_map(|(deadline, _, _)| *deadline)
            .min()
            .map_or(Duration::from_secs(3600), |d| {
                d.saturating_duration_since(Instant::now())
            });
        match receiver.recv_timeout(wait) {
            Ok((index, result)) => {
                if let Some((_, _, thread)) = running.remove(&index) {
                    // It has sent its result: it ends at once.
                    let _ = thread.join();
                    ended(index, Ended::Done(result));
                }
            }
            Err(_) => {
                let now = Instant::now();
                let mut expired: Vec<usize> = running
                    .iter()
                    .filter(|(_, (deadline, _, _))| deadline.is_some_and(|d| d <= now))
                    .map(|(&index, _)| index)
                    .collect();
                expired.sort_unstable();
                for index in expired {
                    if let Some((_, abandoned, _)) = running.remove(&index) {
                        abandoned.store(true, Ordering::SeqCst);
                        ended(index, Ended::TimedOut);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_item_that_hangs_times_out_and_the_others_complete() {
        let work = Arc::new(|index: usize, abandoned: &AtomicBool| {
            if index == 1 {
                // Hangs until abandoned (so that the test leaves no thread behind).
                while !abandoned.load(Ordering::SeqCst) {
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            index * 10
        });
        let start = Instant::now();
        let mut ends = Vec::new();
        run_with_deadlines(
            5,
            2,
            |_| Some(Instant::now() + Duration::from_millis(300)),
            work,
            |index, how| ends.push((index, how)),
        );
        assert!(start.elapsed() < Duration::from_secs(5));
        assert_eq!(ends.len(), 5);
        for (index, how) in &ends {
            match how {
                Ended::Done(value) => assert_eq!(*value, index * 10),
                Ended::TimedOut => assert_eq!(*index, 1),
                Ended::NoThread(e) => panic!("{e}"),
            }
        }
        assert_eq!(
            ends.iter()
                .filter(|(_, how)| matches!(how, Ended::TimedOut))
                .count(),
            1
        );
    }

    #[test]
    fn without_deadlines_every_item_runs_to_its_end() {
        let work = Arc::new(|index: usize, _: &AtomicBool| {
            std::thread::sleep(Duration::from_millis(20));
            index
        });
        let mut done = [false; 7];
        run_with_deadlines(
            7,
            3,
            |_| None,
            work,
            |index, how| {
                assert!(matches!(how, Ended::Done(i) if i == index));
                done[index] = true;
            },
        );
        assert!(done.iter().all(|&d| d));
    }
}
