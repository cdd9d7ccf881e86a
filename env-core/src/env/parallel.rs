//! Threading: a fork-join pool for one call per control step, and the per-thread working
//! memory.
//!
//! The pool: the calling thread and `workers` persistent
//! threads each run one part of a job, then the caller waits for all of them.
//!
//! Why not rayon's pool: a control step of 1024 sub-environments takes about 200 microseconds
//! per thread, and rayon's idle workers go to sleep within microseconds, so every step paid a
//! measured ~27 microseconds to wake the worker and as much to wake the waiting caller (2
//! threads gave 1.4x instead of 2x at N = 1024). Here idle workers spin for a while
//! ([`SPIN_TIME`]) before parking, so back-to-back steps hand over in well under a
//! microsecond, and parked workers cost nothing between episodes of a training loop.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::road::SynthScratch;

/// How long an idle worker spins for the next job before parking.
pub const SPIN_TIME: Duration = Duration::from_micros(300);

/// The job being run: a type- and lifetime-erased `&(dyn Fn(usize) + Sync)`.
#[derive(Clone, Copy)]
struct Job {
    work: *const (dyn Fn(usize) + Sync + 'static),
    parts: usize,
    /// The epoch this job was published with.
    epoch: u64,
}

// SAFETY: the pointee is `Sync`, and `run` keeps it alive until every worker is done with it.
unsafe impl Send for Job {}

struct Inner {
    /// Bumped once per job; workers run a job when they see a new epoch.
    epoch: AtomicU64,
    job: Mutex<Option<Job>>,
    /// Parts handed to workers that have not finished yet.
    pending: AtomicUsize,
    /// Workers parked on `wake`.
    sleepers: AtomicUsize,
    lock: Mutex<()>,
    wake: Condvar,
    shutdown: AtomicBool,
    panicked: AtomicBool,
}

/// The pool. Dropping it stops and joins the workers.
pub struct SpinPool {
    inner: Arc<Inner>,
    handles: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for SpinPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpinPool")
            .field("workers", &self.handles.len())
            .finish()
    }
}

impl SpinPool {
    /// Start `workers` threads (the caller of [`SpinPool::run`] is one more).
    pub fn new(workers: usize) -> std::io::Result<Self> {
        let inner = Arc::new(Inner {
            epoch: AtomicU64::new(0),
            job: Mutex::new(None),
            pending: AtomicUsize::new(0),
            sleepers: AtomicUsize::new(0),
            lock: Mutex::new(()),
            wake: Condvar::new(),
            shutdown: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
        });
        let mut handles = Vec::with_capacity(workers);
        for index in 0..workers {
            let shared = Arc::clone(&inner);
            let handle = std::thread::Builder::new()
                .name(format!("suspension-gym-{index}"))
                .spawn(move || worker(&shared, index + 1));
            match handle {
                Ok(h) => handles.push(h),
                Err(e) => {
                    // Stop the ones already started before reporting.
                    drop(SpinPool { inner, handles });
                    return Err(e);
                }
            }
        }
        Ok(Self { inner, handles })
    }

    /// Number of threads a job runs on (workers plus the caller).
    pub fn threads(&self) -> usize {
        self.handles.len() + 1
    }

    /// Run `work(p)` for every part p in 0..parts (at most [`SpinPool::threads`]): part 0 on
    /// the calling thread, the others on the workers; return when all are done. A panic in any
    /// part is re-raised here after every part has finished.
    pub fn run(&self, parts: usize, work: &(dyn Fn(usize) + Sync)) {
        assert!(parts <= self.threads(), "more parts than threads");
        if parts <= 1 {
            if parts == 1 {
                work(0);
            }
            return;
        }
        // SAFETY: only the lifetime is erased; we do not return before `pending` is zero,
        // i.e. before the last worker has stopped using the reference.
        let work_static: &'static (dyn Fn(usize) + Sync) = unsafe { std::mem::transmute(work) };
        let epoch = self.inner.epoch.load(Ordering::SeqCst) + 1;
        self.inner.pending.store(parts - 1, Ordering::SeqCst);
        *self.inner.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(Job {
            work: work_static,
            parts,
            epoch,
        });
        self.inner.epoch.store(epoch, Ordering::SeqCst);
        if self.inner.sleepers.load(Ordering::SeqCst) > 0 {
            let _guard = self.inner.lock.lock().unwrap_or_else(|e| e.into_inner());
            self.inner.wake.notify_all();
        }
        let mine = catch_unwind(AssertUnwindSafe(|| work(0)));
        let mut spins = 0u32;
        while self.inner.pending.load(Ordering::Acquire) != 0 {
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        *self.inner.job.lock().unwrap_or_else(|e| e.into_inner()) = None;
        if let Err(payload) = mine {
            std::panic::resume_unwind(payload);
        }
        if self.inner.panicked.swap(false, Ordering::SeqCst) {
            panic!("a worker of the suspension_gym pool panicked");
        }
    }
}

fn worker(inner: &Inner, index: usize) {
    // The last epoch this worker has dealt with (run its part of, or found finished).
    let mut seen = 0u64;
    loop {
        // Wait for a new epoch: spin first, then park.
        let start = Instant::now();
        let mut spins = 0u32;
        let mut observed = inner.epoch.load(Ordering::Acquire);
        while observed == seen && !inner.shutdown.load(Ordering::Acquire) {
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(256) {
                std::hint::spin_loop();
            } else if start.elapsed() < SPIN_TIME {
                // Let other threads run if the machine is oversubscribed.
                std::thread::yield_now();
            } else {
                let mut guard = inner.lock.lock().unwrap_or_else(|e| e.into_inner());
                inner.sleepers.fetch_add(1, Ordering::SeqCst);
                while inner.epoch.load(Ordering::SeqCst) == seen
                    && !inner.shutdown.load(Ordering::SeqCst)
                {
                    guard = inner.wake.wait(guard).unwrap_or_else(|e| e.into_inner());
                }
                inner.sleepers.fetch_sub(1, Ordering::SeqCst);
            }
            observed = inner.epoch.load(Ordering::Acquire);
        }
        if inner.shutdown.load(Ordering::Acquire) {
            return;
        }
        let job = *inner.job.lock().unwrap_or_else(|e| e.into_inner());
        match job {
            Some(job) if job.epoch > seen => {
                seen = job.epoch;
                if index < job.parts {
                    // SAFETY: `run` keeps the closure alive until `pending` reaches zero, which
                    // happens only after this call returns.
                    let work = unsafe { &*job.work };
                    if catch_unwind(AssertUnwindSafe(|| work(index))).is_err() {
                        inner.panicked.store(true, Ordering::SeqCst);
                    }
                    inner.pending.fetch_sub(1, Ordering::AcqRel);
                }
            }
            // The job of `observed` is already over: it had no part for this worker (a job
            // waits for all its parts before it is cleared).
            _ => seen = observed,
        }
    }
}

impl Drop for SpinPool {
    fn drop(&mut self) {
        self.inner.shutdown.store(true, Ordering::SeqCst);
        {
            let _guard = self.inner.lock.lock().unwrap_or_else(|e| e.into_inner());
            self.inner.wake.notify_all();
        }
        for handle in self.handles.drain(..) {
            let _ = handle.join();
        }
    }
}

/// Run `work` on every part, the calling thread taking the first and the pool's workers the
/// others. Without a pool, everything runs here.
pub(super) fn run_parts<I: Send>(
    pool: Option<&SpinPool>,
    parts: impl Iterator<Item = I>,
    work: impl Fn(I) + Sync,
) {
    match pool {
        None => parts.for_each(work),
        Some(pool) => {
            // One slot per part (a handful per step), from which each thread takes its own.
            let slots: Vec<std::sync::Mutex<Option<I>>> =
                parts.map(|p| std::sync::Mutex::new(Some(p))).collect();
            pool.run(slots.len(), &|p| {
                let part = slots[p].lock().unwrap_or_else(|e| e.into_inner()).take();
                if let Some(part) = part {
                    work(part);
                }
            });
        }
    }
}

thread_local! {
    /// Working memory of road synthesis, one per thread (reused across resets).
    static SCRATCH: std::cell::RefCell<SynthScratch> = std::cell::RefCell::new(SynthScratch::default());
}

/// Run `f` with this thread's synthesis scratch.
pub(super) fn with_scratch<R>(f: impl FnOnce(&mut SynthScratch) -> R) -> R {
    SCRATCH.with(|cell| f(&mut cell.borrow_mut()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_part_runs_once_per_job() {
        let pool = SpinPool::new(3).unwrap();
        let counts: Vec<AtomicUsize> = (0..4).map(|_| AtomicUsize::new(0)).collect();
        for round in 0..2000 {
            let parts = 1 + round % 4;
            pool.run(parts, &|p| {
                counts[p].fetch_add(1, Ordering::Relaxed);
            });
            if round % 500 == 0 {
                // Let the workers park, then wake them.
                std::thread::sleep(SPIN_TIME * 3);
            }
        }
        let total: usize = counts.iter().map(|c| c.load(Ordering::Relaxed)).sum();
        assert_eq!(total, (0..2000).map(|r| 1 + r % 4).sum::<usize>());
        assert_eq!(counts[0].load(Ordering::Relaxed), 2000);
    }

    #[test]
    fn borrowed_data_is_safe_to_use() {
        let pool = SpinPool::new(1).unwrap();
        let mut data = vec![0u64; 2];
        let cells: Vec<std::sync::Mutex<&mut u64>> =
            data.iter_mut().map(std::sync::Mutex::new).collect();
        pool.run(2, &|p| **cells[p].lock().unwrap() += p as u64 + 1);
        drop(cells);
        assert_eq!(data, vec![1, 2]);
    }

    #[test]
    fn a_panicking_part_is_reported_and_the_pool_survives() {
        let pool = SpinPool::new(1).unwrap();
        let result = catch_unwind(AssertUnwindSafe(|| {
            pool.run(2, &|p| {
                if p == 1 {
                    panic!("boom");
                }
            })
        }));
        assert!(result.is_err());
        let done = AtomicUsize::new(0);
        pool.run(2, &|_| {
            done.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(done.load(Ordering::Relaxed), 2);
    }
}
