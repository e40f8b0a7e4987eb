//! The loader's mutation fuzzer (`lamplight::fuzz`): a CI-sized run with no panics,
//! hangs or runaway allocations, the saved reproducers, and the harness's own detectors.

use lamplight::fuzz::{
    FuzzConfig, Outcome, PeakAlloc, calibrate, guarded, peak_allocation, run, run_case, seeds_in,
};
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

/// The allocation counter is global: tests that read it take turns.
static SERIAL: Mutex<()> = Mutex::new(());

fn config(cases: u64) -> FuzzConfig {
    FuzzConfig {
        cases,
        seed: 23,
        case_timeout: Duration::from_secs(20),
        case_memory_limit: 512 << 20,
        crash_dir: Some(std::env::temp_dir().join("lamplight-fuzz-crashes")),
        render_every: 0,
    }
}

fn seeds() -> Vec<lamplight::fuzz::Seed> {
    let mut s = seeds_in(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets")
            .as_path(),
    )
    .expect("reading assets/");
    assert!(s.len() >= 20, "only {} seed files", s.len());
    calibrate(&mut s);
    s
}

#[test]
fn fuzz_5000_cases_without_panics_hangs_or_large_allocations() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    PeakAlloc::installed();
    let mut c = config(5000);
    c.render_every = 150; // every 150th loaded case: a handful of frames on the real driver
    let r = run(seeds(), &c);
    for f in r.panics.iter().chain(&r.hangs).chain(&r.memory) {
        eprintln!("{f:?}");
    }
    assert_eq!(r.cases, 5000);
    assert_eq!(r.findings(), 0, "panics {:?}", r.panics);
    assert!(r.render_errors.is_empty(), "{:?}", r.render_errors);
    assert!(r.rendered >= 3, "only {} frames rendered", r.rendered);
    assert!(r.loaded >= 250, "only {} of 5000 cases loaded", r.loaded);
    assert!(r.errors.len() >= 8, "few distinct errors: {:?}", r.errors);
    assert!(r.mutations.len() >= 15, "mutations: {:?}", r.mutations);
    let peak = r.max_case_bytes.expect("PeakAlloc is installed");
    assert!(peak < 512 << 20, "a case allocated {} MiB", peak >> 20);
    eprintln!(
        "{} cases, {:.0}/s, {} loaded, errors {:?}, peak {} MiB",
        r.cases,
        r.cases_per_second(),
        r.loaded,
        r.errors,
        peak >> 20
    );
}

#[test]
fn fuzz_corpus_reproducers_fail_typed_without_allocating() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    PeakAlloc::installed();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        let Some((kind, _)) = name.split_once("__") else {
            continue; // README
        };
        let bytes = std::fs::read(&p).unwrap();
        let (outcome, peak) = peak_allocation(|| run_case(&bytes, Some(&dir)));
        assert_eq!(outcome, Outcome::Error(kind_static(kind)), "{name}");
        assert!(peak < 16 << 20, "{name} allocated {} MiB", peak >> 20);
        n += 1;
    }
    assert!(n >= 5, "{n} reproducers");
}

fn kind_static(kind: &str) -> &'static str {
    Box::leak(kind.to_owned().into_boxed_str())
}

#[test]
fn fuzz_harness_reports_panics_hangs_and_allocations() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    PeakAlloc::installed();
    assert_eq!(
        guarded(|| panic!("boom {}", 7)),
        Outcome::Panic("boom 7".into())
    );
    let (_, peak) = peak_allocation(|| std::hint::black_box(vec![1u8; 8 << 20]));
    assert!(peak >= 8 << 20, "peak {peak}");
    // A limit no case meets, and a timeout no case meets: both are reported.
    let mut c = config(20);
    c.case_memory_limit = 1;
    c.crash_dir = None;
    let r = run(seeds(), &c);
    assert_eq!(r.memory.len(), 20);
    let mut c = config(20);
    c.case_timeout = Duration::ZERO;
    c.crash_dir = None;
    let r = run(seeds(), &c);
    assert_eq!(r.hangs.len(), 1, "the run stops at its first hang");
}
