//! Peak memory at both benchmark scales, and the allocations of one tick (issue 5).
//!
//! `cargo bench --bench peak_memory` runs each scale in a child process of its own (VmHWM, the
//! peak resident set the kernel reports in /proc/self/status, is per process), which builds the
//! scale's state (see `scene/mod.rs`), runs three ticks of its estimator (`predict_to` dt ahead,
//! `apply_scan` with 10 detections, `fused_map`; default tuning) and prints its peak, its
//! resident set, the bytes of belief mass, and the heap allocations of the last tick by phase,
//! counted by a counting global allocator.

// Each benchmark binary uses its own part of the shared scene.
#[allow(dead_code)]
mod scene;

use std::alloc::{GlobalAlloc, Layout, System};
use std::process::Command;
use std::sync::atomic::{AtomicU64, Ordering};

use scene::{Scale, Scene};

/// The system allocator, counting allocations and bytes asked for.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator; the counters are atomics.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(layout.size() as u64, Ordering::Relaxed);
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        BYTES.fetch_add(new_size as u64, Ordering::Relaxed);
        // SAFETY: forwarded unchanged; `ptr` came from this allocator, i.e. from System.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged; `ptr` came from this allocator, i.e. from System.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations and bytes since the last call.
fn allocations_since(last: &mut (u64, u64)) -> (u64, u64) {
    let now = (
        ALLOCATIONS.load(Ordering::Relaxed),
        BYTES.load(Ordering::Relaxed),
    );
    let delta = (now.0 - last.0, now.1 - last.1);
    *last = now;
    delta
}

/// A `Vm...:` line of /proc/self/status, in MB.
fn status_mb(key: &str) -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    kb * 1024.0 / 1e6
}

/// The child: one scale, measured.
fn measure(scale: Scale) {
    let scene = Scene::build(scale);
    let built_hwm = status_mb("VmHWM:");
    let (description, mass) = (scene.describe(), scene.mass_bytes());
    let dt = scene.estimator.config().dt;
    let mut scan = scene.scan(10);
    // The scene's own estimator ticks (default tuning): no second copy.
    let Scene { mut estimator, .. } = scene;
    let (mut work, mut map) = (probmap::map::Workspace::new(), Vec::new());
    let mut last = (0, 0);
    let mut phases = Vec::new();
    for tick in 1..=3 {
        let t = estimator.time() + dt;
        allocations_since(&mut last);
        estimator.predict_to(t);
        let predict = allocations_since(&mut last);
        scan.stamp = t;
        estimator.apply_scan(&scan).expect("a fresh scan");
        let scanned = allocations_since(&mut last);
        estimator.fused_map(&mut work, &mut map);
        let fuse = allocations_since(&mut last);
        if tick == 3 {
            phases = vec![("predict", predict), ("scan_10", scanned), ("fuse", fuse)];
        }
    }
    println!("{description}");
    println!(
        "{}: peak resident {:.0} MB once built, {:.0} MB after three ticks (resident now \
         {:.0} MB; the beliefs held {:.0} MB of mass when built, besides their scratch)",
        scale.name(),
        built_hwm,
        status_mb("VmHWM:"),
        status_mb("VmRSS:"),
        mass as f64 / 1e6,
    );
    for (phase, (count, bytes)) in phases {
        println!(
            "{}: third tick, {phase}: {count} allocations, {:.3} MB",
            scale.name(),
            bytes as f64 / 1e6
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--scale") {
        let scale = args
            .get(i + 1)
            .and_then(|s| Scale::from_name(s))
            .expect("--scale paper|large");
        measure(scale);
        return;
    }
    // cargo bench passes --bench; a test run (`cargo test --benches`) passes nothing to do.
    if !args.iter().any(|a| a == "--bench") {
        return;
    }
    let exe = std::env::current_exe().expect("the benchmark binary");
    for scale in Scale::ALL {
        let status = Command::new(&exe)
            .args(["--scale", scale.name()])
            .status()
            .expect("the benchmark binary runs");
        assert!(status.success(), "{} measurement failed", scale.name());
    }
}
