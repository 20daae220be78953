//! Scene fuzz (issue 12): mutated shipped scenes (numbers swapped for
//! extreme or non-finite values, lines deleted, duplicated or inserted,
//! random bytes, truncation) through `Scene::parse`, the drawn bodies, the
//! periodic axes and the preflight. Properties, per case:
//! - no panic;
//! - no allocation beyond [`ALLOC_BOUND`] above the case's start (a counting
//!   global allocator measures the peak): the estimate walks lattices without
//!   storing them, so a scene asking for 10¹² particles costs kilobytes;
//! - no hang: each case finishes within [`HANG_GUARD`] (a hang detector with
//!   a wide margin over the ~0.1 s worst case, not a speed claim);
//! - every rejection names a key of the scene (`Invalid`/`TooLarge`), or is a
//!   parse error naming the file;
//! - every accepted scene fits the preflight's bounds (memory ≤ the machine
//!   given, frames ≤ the output bound).
//!
//! Bounded for CI: 256 cases by default (`PROPTEST_CASES` overrides), about
//! 10 s in release on one core.

use proptest::prelude::*;
use sph_scene::{shipped, MachineMemory, Scene, SceneLoadError};
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The most a case may allocate above its start (bytes).
const ALLOC_BOUND: usize = 64 << 20;
/// A case running longer than this is taken for a hang.
const HANG_GUARD: Duration = Duration::from_secs(30);

const MEM: MachineMemory = MachineMemory {
    available: 16_000_000_000,
    total: 32_000_000_000,
};

struct Counting;
static CURRENT: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let now = CURRENT.fetch_add(l.size(), Ordering::Relaxed) + l.size();
        PEAK.fetch_max(now, Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        CURRENT.fetch_sub(l.size(), Ordering::Relaxed);
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if new > l.size() {
            let now = CURRENT.fetch_add(new - l.size(), Ordering::Relaxed) + new - l.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        } else {
            CURRENT.fetch_sub(l.size() - new, Ordering::Relaxed);
        }
        System.realloc(p, l, new)
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

#[derive(Clone, Debug)]
enum Mutation {
    /// Replace the `n`-th number of the text.
    Number(usize, f64),
    /// Replace the `n`-th array `[…]` by `k` copies of a number.
    Array(usize, usize, f64),
    DeleteLine(usize),
    DuplicateLine(usize),
    InsertLine(usize, usize),
    InsertBytes(usize, Vec<u8>),
    Truncate(usize),
}

/// Lines that caused trouble or could: huge or empty blocks and bodies, a
/// second container, unknown keys.
const SNIPPETS: &[&str] = &[
    "[[fluid-block]]\nmin = [0.0, 0.0]\nmax = [1e300, 1e300]",
    "[[fluid-block]]\nmin = [-1e9, -1e9, -1e9]\nmax = [1e9, 1e9, 1e9]",
    "[[fluid-block]]\nmin = [5.0, 5.0]\nmax = [6.0, 6.0]",
    "[[solid]]\nshape = { type = \"circle\", center = [0.5, 0.5], radius = 1e300 }",
    "[[solid]]\nshape = { type = \"polygon\", vertices = [[0.0, 0.0], [1.0, 0.0], [0.0, nan]] }",
    "[[solid]]\nshape = { type = \"plane\", point = [0.0, 0.0], normal = [0.0, 0.0] }",
    "[resolution]\ndx = 1e-9",
    "[effects.surface-tension]\nsigma = 0.07",
    "dim = 7",
    "periodic = [true, true, true]",
];

fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::sample::select(vec![
            0.0,
            -1.0,
            1e-300,
            5e-324,
            1e-12,
            1e-6,
            1e-4,
            1e-3,
            0.5,
            2.0,
            3.0,
            1e6,
            1e20,
            1e300,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ]),
        prop::num::f64::ANY,
    ]
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (0..64usize, number()).prop_map(|(n, x)| Mutation::Number(n, x)),
        2 => (0..16usize, 0..5usize, number()).prop_map(|(n, k, x)| Mutation::Array(n, k, x)),
        1 => (0..64usize).prop_map(Mutation::DeleteLine),
        1 => (0..64usize).prop_map(Mutation::DuplicateLine),
        2 => (0..64usize, 0..SNIPPETS.len()).prop_map(|(l, s)| Mutation::InsertLine(l, s)),
        1 => (0..4096usize, prop::collection::vec(any::<u8>(), 1..16))
            .prop_map(|(p, b)| Mutation::InsertBytes(p, b)),
        1 => (0..4096usize).prop_map(Mutation::Truncate),
    ]
}

fn toml_number(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:e}")
    }
}

/// Byte spans of the numbers (`[-+]?digit…`) outside comments.
fn number_spans(t: &str) -> Vec<(usize, usize)> {
    let b = t.as_bytes();
    let mut out = Vec::new();
    let (mut i, mut comment) = (0, false);
    while i < b.len() {
        match b[i] {
            b'#' => comment = true,
            b'\n' => comment = false,
            c if !comment
                && (c.is_ascii_digit() || c == b'-')
                && (i == 0 || b" =[,".contains(&b[i - 1])) =>
            {
                let s = i;
                i += 1;
                while i < b.len() && (b[i].is_ascii_alphanumeric() || b"._-+".contains(&b[i])) {
                    i += 1;
                }
                out.push((s, i));
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    out
}

fn apply(text: &str, m: &Mutation) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let at = |n: usize| n % lines.len().max(1);
    match m {
        Mutation::Number(n, x) => {
            let spans = number_spans(text);
            match spans.get(n % spans.len().max(1)) {
                Some(&(a, b)) => format!("{}{}{}", &text[..a], toml_number(*x), &text[b..]),
                None => text.to_string(),
            }
        }
        Mutation::Array(n, k, x) => {
            let opens: Vec<usize> = text.match_indices("= [").map(|(i, _)| i + 2).collect();
            let Some(&a) = opens.get(n % opens.len().max(1)) else {
                return text.to_string();
            };
            let Some(len) = text[a..].find(']') else {
                return text.to_string();
            };
            let v = vec![toml_number(*x); *k].join(", ");
            format!("{}[{v}]{}", &text[..a], &text[a + len + 1..])
        }
        Mutation::DeleteLine(n) => {
            let mut l = lines.clone();
            if !l.is_empty() {
                l.remove(at(*n));
            }
            l.join("\n")
        }
        Mutation::DuplicateLine(n) => {
            let mut l = lines.clone();
            if !l.is_empty() {
                l.insert(at(*n), lines[at(*n)]);
            }
            l.join("\n")
        }
        Mutation::InsertLine(n, s) => {
            let mut l = lines.clone();
            l.insert(at(*n), SNIPPETS[*s]);
            l.join("\n")
        }
        Mutation::InsertBytes(p, bytes) => {
            let mut b = text.as_bytes().to_vec();
            let p = p % (b.len() + 1);
            b.splice(p..p, bytes.iter().copied());
            String::from_utf8_lossy(&b).into_owned()
        }
        Mutation::Truncate(p) => {
            let mut p = p % (text.len() + 1);
            while !text.is_char_boundary(p) {
                p -= 1;
            }
            text[..p].to_string()
        }
    }
}

const TOP_KEYS: &[&str] = &[
    "dim",
    "domain",
    "resolution",
    "time",
    "fluid",
    "fluid-block",
    "solid",
    "effects",
    "flow",
    "ftle",
    "open-boundary",
    "splitting",
    "probe",
];

/// A rejection must name the file, and a value rejection its key.
fn check_rejection(e: &SceneLoadError) -> Result<(), TestCaseError> {
    let m = e.to_string();
    prop_assert!(m.starts_with("fuzz.toml: "), "{}", m);
    match e {
        SceneLoadError::Invalid { key, .. } | SceneLoadError::TooLarge { key, .. } => {
            prop_assert!(
                TOP_KEYS.iter().any(|k| key.starts_with(k)),
                "key `{}` is not a scene key: {}",
                key,
                m
            );
            prop_assert!(m.contains(&format!("`{key}`")), "{}", m);
        }
        SceneLoadError::Parse { message, .. } => prop_assert!(!message.is_empty(), "{}", m),
        other => prop_assert!(false, "unexpected error kind: {}", other),
    }
    Ok(())
}

fn run_case(text: &str) -> Result<(), TestCaseError> {
    let path = Path::new("fuzz.toml");
    let _ = sph_scene::bodies_of_scene(text);
    let _ = sph_scene::periodicity_of_scene(text);
    match Scene::parse(text, path) {
        Err(e) => check_rejection(&e),
        Ok(scene) => match scene.preflight_with(path, false, Some(MEM)) {
            Err(e) => check_rejection(&e),
            Ok(p) => {
                let est = &p.estimate;
                prop_assert!(est.bytes <= MEM.available as f64, "{:?}", est);
                prop_assert!(
                    est.output_bytes() <= sph_scene::preflight::MAX_OUTPUT_BYTES,
                    "{:?}",
                    est
                );
                prop_assert!(est.fluid >= 1.0, "accepted without fluid: {:?}", est);
                Ok(())
            }
        },
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(256),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_scenes_are_refused_by_key_or_fit_the_bounds(
        which in 0..shipped::ALL.len(),
        muts in prop::collection::vec(mutation(), 1..4),
    ) {
        let mut text = shipped::ALL[which].1.to_string();
        for m in &muts {
            text = apply(&text, m);
        }
        let base = CURRENT.load(Ordering::Relaxed);
        PEAK.store(base, Ordering::Relaxed);
        let t0 = Instant::now();
        run_case(&text)?;
        let took = t0.elapsed();
        let peak = PEAK.load(Ordering::Relaxed).saturating_sub(base);
        prop_assert!(peak <= ALLOC_BOUND, "allocated {} bytes for:\n{}", peak, text);
        prop_assert!(took < HANG_GUARD, "took {:?} for:\n{}", took, text);
    }
}

/// The fuzz is not vacuous: over 500 deterministic cases its mutations reach
/// acceptance, value rejections (by key) and parse errors, each at least 5 %.
#[test]
fn the_mutations_reach_every_outcome() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strat = (
        0..shipped::ALL.len(),
        prop::collection::vec(mutation(), 1..4),
    );
    let (mut ok, mut by_key, mut parse) = (0, 0, 0);
    let n = 500;
    for _ in 0..n {
        let (which, muts) = strat.new_tree(&mut runner).expect("tree").current();
        let mut text = shipped::ALL[which].1.to_string();
        for m in &muts {
            text = apply(&text, m);
        }
        let path = Path::new("fuzz.toml");
        match Scene::parse(&text, path).and_then(|s| s.preflight_with(path, false, Some(MEM))) {
            Ok(_) => ok += 1,
            Err(SceneLoadError::Parse { .. }) => parse += 1,
            Err(_) => by_key += 1,
        }
    }
    eprintln!("{n} cases: {ok} accepted, {by_key} refused by key, {parse} parse errors");
    for (what, c) in [
        ("accepted", ok),
        ("refused by key", by_key),
        ("parse errors", parse),
    ] {
        assert!(c * 20 >= n, "{what}: {c} of {n}");
    }
}

/// Every number of every shipped scene, one at a time, set to a tiny
/// positive value (the mutation that found `probe[0].at` missing from
/// [`TOP_KEYS`] in CI: a domain shrunk to 1e-300 puts each probe outside it).
/// Deterministic, so a new scene's keys are checked on every run rather than
/// when the random cases happen to reach them.
#[test]
fn each_number_of_each_shipped_scene_made_tiny_is_refused_by_key_or_fits() {
    let mut cases = 0;
    for (name, text) in shipped::ALL {
        for n in 0..number_spans(text).len() {
            let mutated = apply(text, &Mutation::Number(n, 1e-300));
            cases += 1;
            if let Err(e) = run_case(&mutated) {
                panic!("{name}, number {n} made 1e-300: {e}");
            }
        }
    }
    assert!(cases > 10 * shipped::ALL.len(), "only {cases} cases");
}
