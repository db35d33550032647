//! The process's CPU time (user + system, all threads) as a criterion measurement:
//! on a machine shared with other work it counts what the bench itself computed, where
//! the wall clock also counts the time others held the core. Chosen by
//! `BECO_BENCH_CLOCK=cpu`; the reports read as criterion's usual durations.

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use std::time::Duration;

/// Process CPU time (`CLOCK_PROCESS_CPUTIME_ID`).
pub struct ProcessCpu;

fn now() -> Duration {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) } == 0;
    assert!(ok, "clock_gettime(CLOCK_PROCESS_CPUTIME_ID) failed");
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

impl Measurement for ProcessCpu {
    type Intermediate = Duration;
    type Value = Duration;
    fn start(&self) -> Duration {
        now()
    }
    fn end(&self, start: Duration) -> Duration {
        now().saturating_sub(start)
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, value: &Duration) -> f64 {
        value.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WallTime.formatter()
    }
}

/// Whether `BECO_BENCH_CLOCK=cpu` asks for CPU time.
pub fn cpu_requested() -> bool {
    std::env::var("BECO_BENCH_CLOCK").is_ok_and(|v| v == "cpu")
}

/// Runs `benches` with the clock `BECO_BENCH_CLOCK` asks for (wall time by default).
macro_rules! main_with_clock {
    ($($bench:ident),+) => {
        fn main() {
            if cpu_clock::cpu_requested() {
                let mut c = criterion::Criterion::default()
                    .with_measurement(cpu_clock::ProcessCpu)
                    .configure_from_args();
                $($bench(&mut c);)+
                c.final_summary();
            } else {
                let mut c = criterion::Criterion::default().configure_from_args();
                $($bench(&mut c);)+
                c.final_summary();
            }
        }
    };
}
pub(crate) use main_with_clock;
