//! A seeded mutation fuzzer for the glTF loader (stable Rust, no `cargo-fuzz`).
//!
//! Each case starts from one seed file (every `.gltf`/`.glb` under a folder), applies
//! one to four mutations chosen by a per-case RNG (structural edits of the JSON:
//! numbers to extremes, dropped or duplicated fields, indices out of range, node cycles,
//! huge PNG dimensions; raw edits of the bytes: flips, truncation, splices, GLB chunk
//! headers), then runs [`load_gltf_slice`] and, when that loads, the first frame's
//! CPU-side data ([`FrameData::from_scene`] and [`crate::render::sanitize_frame`]).
//! Cases run on a worker thread under `catch_unwind`; a watchdog on the calling thread
//! records a case that runs past its time limit as a hang, and [`PeakAlloc`] (when a
//! binary installs it) measures each case's peak allocation. Case `i` of a run with
//! seed `s` is reproducible from `(s, i)` alone.

use crate::frame::{FrameData, ViewSettings};
use crate::scene::{Scene, load_gltf_slice};
use serde_json::Value;
use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A global allocator that tracks live and peak bytes while [`PeakAlloc::track`] is on.
/// Install it with `#[global_allocator] static A: PeakAlloc = PeakAlloc;`.
pub struct PeakAlloc;

static TRACKING: AtomicBool = AtomicBool::new(false);
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static INSTALLED: AtomicBool = AtomicBool::new(false);

// SAFETY: every call forwards to `System`; the counters do not affect allocation.
unsafe impl std::alloc::GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() && TRACKING.load(Ordering::Relaxed) {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        if TRACKING.load(Ordering::Relaxed) {
            // Frees of blocks allocated before tracking began may underflow; saturate.
            let _ = LIVE.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |l| {
                Some(l.saturating_sub(layout.size()))
            });
        }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { std::alloc::System.realloc(ptr, layout, new_size) };
        if !p.is_null() && TRACKING.load(Ordering::Relaxed) {
            if new_size >= layout.size() {
                let grow = new_size - layout.size();
                let live = LIVE.fetch_add(grow, Ordering::Relaxed) + grow;
                PEAK.fetch_max(live, Ordering::Relaxed);
            } else {
                let shrink = layout.size() - new_size;
                let _ = LIVE.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |l| {
                    Some(l.saturating_sub(shrink))
                });
            }
        }
        p
    }
}

impl PeakAlloc {
    /// Marks the allocator as installed (call once from the binary that installs it);
    /// without this, [`FuzzReport::max_case_bytes`] stays `None`.
    pub fn installed() {
        INSTALLED.store(true, Ordering::Relaxed);
    }

    /// Starts counting from zero live bytes.
    fn begin() {
        LIVE.store(0, Ordering::Relaxed);
        PEAK.store(0, Ordering::Relaxed);
        TRACKING.store(true, Ordering::Relaxed);
    }

    /// Stops counting; the peak bytes allocated since [`Self::begin`].
    fn end() -> usize {
        TRACKING.store(false, Ordering::Relaxed);
        PEAK.load(Ordering::Relaxed)
    }
}

/// SplitMix64: small, fast, and good enough to drive mutations.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    /// The RNG of case `index` of a run seeded with `seed`.
    pub fn for_case(seed: u64, index: u64) -> Rng {
        let mut r = Rng(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        r.next();
        r
    }

    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    pub fn chance(&mut self, p: f64) -> bool {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// One seed file: its bytes and, when it is JSON or GLB, the parsed document.
#[derive(Clone, Debug)]
pub struct Seed {
    pub name: String,
    pub bytes: Vec<u8>,
    /// The folder external buffers and images resolve against.
    pub base_dir: PathBuf,
    json: Option<Value>,
    /// The GLB binary chunk (GLB seeds only).
    bin: Option<Vec<u8>>,
    is_glb: bool,
    /// Relative cost of a case (the seed's own load time), for weighting.
    weight: f64,
}

impl Seed {
    pub fn new(name: impl Into<String>, bytes: Vec<u8>, base_dir: PathBuf) -> Seed {
        let is_glb = bytes.starts_with(b"glTF");
        let (json, bin) = if is_glb {
            match glb_chunks(&bytes) {
                Some((j, b)) => (serde_json::from_slice(j).ok(), b.map(<[u8]>::to_vec)),
                None => (None, None),
            }
        } else {
            (serde_json::from_slice(&bytes).ok(), None)
        };
        Seed {
            name: name.into(),
            bytes,
            base_dir,
            json,
            bin,
            is_glb,
            weight: 1.0,
        }
    }
}

/// Every `.gltf` and `.glb` under `dir` (recursively), sorted by path.
pub fn seeds_in(dir: &Path) -> std::io::Result<Vec<Seed>> {
    let mut paths = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d)? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            } else if matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("gltf") | Some("glb")
            ) {
                paths.push(p);
            }
        }
    }
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p)?;
            let name = p.strip_prefix(dir).unwrap_or(&p).display().to_string();
            Ok(Seed::new(name, bytes, p.parent().unwrap_or(dir).to_owned()))
        })
        .collect()
}

/// The JSON and BIN chunks of a well-formed GLB (seeds only; the loader has its own).
fn glb_chunks(b: &[u8]) -> Option<(&[u8], Option<&[u8]>)> {
    let u32_at = |at: usize| Some(u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize);
    let json_len = u32_at(12)?;
    let json = b.get(20..20 + json_len)?;
    let at = 20 + json_len;
    let bin = u32_at(at).and_then(|len| b.get(at + 8..at + 8 + len));
    Some((json, bin))
}

fn build_glb(json: &[u8], bin: Option<&[u8]>) -> Vec<u8> {
    let pad = |n: usize| n.div_ceil(4) * 4;
    let mut out = Vec::with_capacity(28 + json.len() + bin.map_or(0, |b| b.len()) + 8);
    let total = 12 + 8 + pad(json.len()) + bin.map_or(0, |b| 8 + pad(b.len()));
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((pad(json.len()) as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.resize(20 + pad(json.len()), b' ');
    if let Some(bin) = bin {
        out.extend((pad(bin.len()) as u32).to_le_bytes());
        out.extend(b"BIN\0");
        out.extend(bin);
        out.resize(total, 0);
    }
    out
}

/// Numbers a mutation writes: extremes of f32, of counts and of indices.
const EXTREME_NUMBERS: &[f64] = &[
    0.0,
    -0.0,
    -1.0,
    1.0,
    0.5,
    1e-45,
    1e-30,
    1e30,
    1e38,
    -1e38,
    3.4028235e38,
    1e39, // infinite as an f32
    -1e39,
    1e300,
    65535.0,
    65536.0,
    2147483647.0,
    2147483648.0,
    4294967295.0,
    4294967296.0,
    1e9,
    9007199254740992.0,
    1.8446744073709552e19,
];

const COUNT_KEYS: &[&str] = &["count", "byteLength", "byteOffset", "byteStride"];
const ENUM_KEYS: &[(&str, &[&str])] = &[
    (
        "type",
        &[
            "SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4", "BOGUS",
        ],
    ),
    ("alphaMode", &["OPAQUE", "MASK", "BLEND", "GLASS"]),
    ("mimeType", &["image/png", "image/jpeg", "image/ktx2", ""]),
];

/// A path into a JSON value.
#[derive(Clone, Debug)]
enum Seg {
    Key(String),
    Index(usize),
}

fn get_mut<'a>(v: &'a mut Value, path: &[Seg]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, s| match s {
        Seg::Key(k) => v.get_mut(k.as_str()),
        Seg::Index(i) => v.get_mut(*i),
    })
}

/// Picks a random node of `v` satisfying `want(key, value)` by reservoir sampling.
fn pick_path(
    v: &Value,
    rng: &mut Rng,
    want: &dyn Fn(Option<&str>, &Value) -> bool,
) -> Option<Vec<Seg>> {
    fn walk(
        v: &Value,
        key: Option<&str>,
        path: &mut Vec<Seg>,
        seen: &mut u64,
        best: &mut Option<Vec<Seg>>,
        rng: &mut Rng,
        want: &dyn Fn(Option<&str>, &Value) -> bool,
    ) {
        if want(key, v) {
            *seen += 1;
            if rng.below(*seen as usize) == 0 {
                *best = Some(path.clone());
            }
        }
        match v {
            Value::Object(m) => {
                for (k, c) in m {
                    // Data URIs are long strings with nothing to walk.
                    path.push(Seg::Key(k.clone()));
                    walk(c, Some(k), path, seen, best, rng, want);
                    path.pop();
                }
            }
            Value::Array(a) => {
                for (i, c) in a.iter().enumerate() {
                    path.push(Seg::Index(i));
                    walk(c, key, path, seen, best, rng, want);
                    path.pop();
                }
            }
            _ => {}
        }
    }
    let (mut seen, mut best) = (0, None);
    walk(v, None, &mut Vec::new(), &mut seen, &mut best, rng, want);
    best
}

fn number(x: f64) -> Value {
    if x.fract() == 0.0 && x.abs() < 1.8e19 {
        if x >= 0.0 {
            return Value::from(x as u64);
        }
        return Value::from(x as i64);
    }
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// A PNG with only a signature, an IHDR of `w` x `h` (valid CRC), a tiny IDAT and IEND.
pub fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |ty: &[u8], data: &[u8]| {
        out.extend((data.len() as u32).to_be_bytes());
        let mut body = ty.to_vec();
        body.extend(data);
        out.extend(&body);
        out.extend(crc32(&body).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]); // 8-bit RGBA
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]);
    chunk(b"IEND", &[]);
    out
}

fn crc32(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

const HUGE_DIMS: &[u32] = &[0, 1, 16384, 16385, 65535, 1 << 20, 0x7FFF_FFFF, u32::MAX];

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k)) as usize & 63] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Applies one structural mutation to `doc`; returns its name, or `None` if the
/// document had nothing it applies to.
fn mutate_json(
    doc: &mut Value,
    rng: &mut Rng,
    dup_key: &mut Option<(Vec<Seg>, String)>,
) -> Option<&'static str> {
    // Weighted towards edits that still parse, so more cases reach the importer.
    const TABLE: [u8; 20] = [0, 0, 0, 0, 2, 3, 3, 3, 4, 4, 5, 5, 6, 7, 8, 8, 9, 9, 10, 10];
    match TABLE[rng.below(TABLE.len())] {
        0 | 1 => {
            let p = pick_path(doc, rng, &|_, v| v.is_number())?;
            *get_mut(doc, &p)? = number(*rng.pick(EXTREME_NUMBERS));
            Some("number")
        }
        2 => {
            let p = pick_path(doc, rng, &|k, v| {
                v.is_number() && k.is_some_and(|k| COUNT_KEYS.contains(&k))
            })?;
            *get_mut(doc, &p)? =
                number(*rng.pick(&[0.0, 1.0, 3.0, 1e9, 4294967295.0, 1e15, 9007199254740992.0]));
            Some("count")
        }
        3 => {
            // An index (an unsigned integer) pointed past its array or far beyond.
            let p = pick_path(doc, rng, &|_, v| v.is_u64())?;
            let v = get_mut(doc, &p)?;
            let cur = v.as_u64().unwrap_or(0);
            *v = number(*rng.pick(&[
                cur as f64 + 1.0,
                cur as f64 + 100.0,
                65536.0,
                2147483648.0,
                4294967295.0,
                -1.0,
            ]));
            Some("index")
        }
        4 => {
            let p = pick_path(doc, rng, &|_, v| {
                v.as_object().is_some_and(|m| !m.is_empty())
            })?;
            let m = get_mut(doc, &p)?.as_object_mut()?;
            let k = m.keys().nth(rng.below(m.len()))?.clone();
            m.remove(&k);
            Some("drop-field")
        }
        5 => {
            let p = pick_path(doc, rng, &|_, v| {
                v.as_array().is_some_and(|a| !a.is_empty())
            })?;
            let a = get_mut(doc, &p)?.as_array_mut()?;
            let e = a[rng.below(a.len())].clone();
            let at = rng.below(a.len() + 1);
            a.insert(at, e);
            Some("duplicate-element")
        }
        6 => {
            let p = pick_path(doc, rng, &|_, v| {
                v.as_object().is_some_and(|m| !m.is_empty())
            })?;
            let m = get_mut(doc, &p)?.as_object()?;
            let k = m.keys().nth(rng.below(m.len()))?.clone();
            *dup_key = Some((p, k));
            Some("duplicate-key")
        }
        7 => {
            let p = pick_path(doc, rng, &|_, _| true)?;
            *get_mut(doc, &p)? = rng
                .pick(&[
                    Value::Null,
                    Value::Bool(true),
                    Value::from("x"),
                    Value::Array(vec![]),
                    Value::Object(Default::default()),
                    number(-0.5),
                ])
                .clone();
            Some("retype")
        }
        8 => {
            let p = pick_path(doc, rng, &|k, _| {
                matches!(
                    k,
                    Some(
                        "componentType"
                            | "mode"
                            | "type"
                            | "alphaMode"
                            | "mimeType"
                            | "magFilter"
                            | "minFilter"
                            | "wrapS"
                            | "wrapT"
                            | "target"
                    )
                )
            })?;
            let v = get_mut(doc, &p)?;
            *v = if v.is_string() {
                let key = match p.last() {
                    Some(Seg::Key(k)) => k.clone(),
                    _ => String::new(),
                };
                let choices = ENUM_KEYS
                    .iter()
                    .find(|(k, _)| *k == key)
                    .map_or(&["BOGUS"][..], |(_, c)| c);
                Value::from(*rng.pick(choices))
            } else {
                number(*rng.pick(&[
                    0.0, 4.0, 6.0, 7.0, 5120.0, 5121.0, 5122.0, 5123.0, 5125.0, 5126.0, 5127.0,
                    9728.0, 9987.0, 33071.0, 34962.0,
                ]))
            };
            Some("enum")
        }
        9 => {
            let nodes = doc.get_mut("nodes")?.as_array_mut()?;
            if nodes.is_empty() {
                return None;
            }
            let (a, b) = (rng.below(nodes.len()), rng.below(nodes.len()));
            for (from, to) in [(a, b), (b, a)] {
                let n = nodes[from].as_object_mut()?;
                let children = n.entry("children").or_insert_with(|| Value::Array(vec![]));
                if let Some(c) = children.as_array_mut() {
                    c.push(Value::from(to as u64));
                }
            }
            Some("node-cycle")
        }
        _ => {
            let images = doc.get_mut("images")?.as_array_mut()?;
            if images.is_empty() {
                return None;
            }
            let i = rng.below(images.len());
            let (w, h) = (*rng.pick(HUGE_DIMS), *rng.pick(HUGE_DIMS));
            let uri = format!("data:image/png;base64,{}", base64(&png_header_only(w, h)));
            let img = images[i].as_object_mut()?;
            img.remove("bufferView");
            img.insert("uri".into(), Value::from(uri));
            Some("huge-image")
        }
    }
}

/// Serialises `doc`, with the key at `dup` written twice when given.
fn serialise(doc: &Value, dup: Option<(Vec<Seg>, String)>) -> Vec<u8> {
    let Some((path, key)) = dup else {
        return serde_json::to_vec(doc).unwrap_or_default();
    };
    const MARK: &str = "\u{1}LAMPLIGHT_DUP\u{1}";
    let mut doc = doc.clone();
    let Some(obj) = get_mut(&mut doc, &path) else {
        return serde_json::to_vec(&doc).unwrap_or_default();
    };
    let original = std::mem::replace(obj, Value::from(MARK));
    let mut text = serde_json::to_string(&original).unwrap_or_default();
    if let Some(v) = original.get(&key) {
        let entry = format!("{}:{},", Value::from(key.as_str()), v);
        text.insert_str(1, &entry);
    }
    let outer = serde_json::to_string(&doc).unwrap_or_default();
    outer
        .replacen(&Value::from(MARK).to_string(), &text, 1)
        .into_bytes()
}

/// Applies one raw mutation to `bytes`.
fn mutate_bytes(bytes: &mut Vec<u8>, rng: &mut Rng, seeds: &[Seed]) -> &'static str {
    if bytes.is_empty() {
        bytes.extend(b"glTF");
        return "empty";
    }
    match rng.below(7) {
        0 | 1 => {
            for _ in 0..1 + rng.below(16) {
                let i = rng.below(bytes.len());
                bytes[i] ^=
                    1 << rng.below(8) as u8 | rng.next() as u8 & (rng.chance(0.3) as u8 * 0xff);
            }
            "flip"
        }
        2 => {
            bytes.truncate(rng.below(bytes.len()));
            "truncate"
        }
        3 => {
            let other = &rng.pick(seeds).bytes;
            if other.is_empty() {
                return "splice";
            }
            let start = rng.below(other.len());
            let len = (1 + rng.below(4096)).min(other.len() - start);
            let at = rng.below(bytes.len());
            let piece = other[start..start + len].to_vec();
            if rng.chance(0.5) {
                let end = (at + len).min(bytes.len());
                bytes.splice(at..end, piece);
            } else {
                bytes.splice(at..at, piece);
            }
            "splice"
        }
        4 => {
            // A number in the text made NaN, inf or out of range.
            let digits: Vec<usize> = (0..bytes.len().min(1 << 20))
                .filter(|&i| {
                    bytes[i].is_ascii_digit() && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric())
                })
                .collect();
            if digits.is_empty() {
                return "text-number";
            }
            let at = *rng.pick(&digits);
            let end = (at..bytes.len())
                .find(|&i| !matches!(bytes[i], b'0'..=b'9' | b'.' | b'e' | b'E' | b'-' | b'+'))
                .unwrap_or(bytes.len());
            const REPL: [&[u8]; 7] = [
                b"NaN",
                b"Infinity",
                b"-Infinity",
                b"1e999",
                b"-",
                b"1e-999",
                b"99999999999999999999999",
            ];
            let repl: &[u8] = REPL[rng.below(REPL.len())];
            bytes.splice(at..end, repl.iter().copied());
            "text-number"
        }
        5 => {
            // GLB header and chunk lengths.
            if bytes.len() >= 20 && bytes.starts_with(b"glTF") {
                let field = *rng.pick(&[8usize, 12, 16]);
                let json_len =
                    u32::from_le_bytes(bytes[12..16].try_into().unwrap_or([0; 4])) as usize;
                let field = if rng.chance(0.3) && 20 + json_len + 4 <= bytes.len() {
                    20 + json_len
                } else {
                    field
                };
                let v = *rng.pick(&[
                    0u32,
                    1,
                    3,
                    7,
                    u32::MAX,
                    0x7FFF_FFFF,
                    (bytes.len() as u32).wrapping_add(4),
                ]);
                if field + 4 <= bytes.len() {
                    bytes[field..field + 4].copy_from_slice(&v.to_le_bytes());
                }
                "glb-length"
            } else {
                let at = rng.below(bytes.len());
                let len = rng.below(256).min(bytes.len() - at);
                let dup = bytes[at..at + len].to_vec();
                bytes.splice(at..at, dup);
                "duplicate-bytes"
            }
        }
        _ => {
            // PNG dimensions inside the file (GLB bufferView images).
            let sigs: Vec<usize> = bytes
                .windows(8)
                .enumerate()
                .filter(|(_, w)| *w == b"\x89PNG\r\n\x1a\n")
                .map(|(i, _)| i)
                .collect();
            if sigs.is_empty() {
                let i = rng.below(bytes.len());
                bytes[i] = rng.next() as u8;
                return "flip";
            }
            let at = *rng.pick(&sigs) + 16;
            if at + 8 <= bytes.len() {
                bytes[at..at + 4].copy_from_slice(&rng.pick(HUGE_DIMS).to_be_bytes());
                bytes[at + 4..at + 8].copy_from_slice(&rng.pick(HUGE_DIMS).to_be_bytes());
                if at + 17 <= bytes.len() {
                    let crc = crc32(&bytes[at - 4..at + 13]);
                    bytes[at + 13..at + 17].copy_from_slice(&crc.to_be_bytes());
                }
            }
            "png-dims"
        }
    }
}

/// Case `index` of a run seeded with `seed`: the seed file it starts from, its bytes
/// and the mutations applied.
pub fn make_case(seeds: &[Seed], seed: u64, index: u64) -> (usize, Vec<u8>, Vec<&'static str>) {
    let mut rng = Rng::for_case(seed, index);
    let s = pick_weighted(seeds, &mut rng);
    let src = &seeds[s];
    let mut applied = Vec::new();
    let mut bytes = src.bytes.clone();
    if let Some(json) = src.json.as_ref().filter(|_| rng.chance(0.75)) {
        let mut doc = json.clone();
        let mut dup = None;
        for _ in 0..1 + rng.below(3) {
            if let Some(m) = mutate_json(&mut doc, &mut rng, &mut dup) {
                applied.push(m);
            }
        }
        let text = serialise(&doc, dup);
        bytes = if src.is_glb {
            build_glb(&text, src.bin.as_deref())
        } else {
            text
        };
    }
    if applied.is_empty() || rng.chance(0.15) {
        for _ in 0..1 + rng.below(2) {
            applied.push(mutate_bytes(&mut bytes, &mut rng, seeds));
        }
    }
    (s, bytes, applied)
}

fn pick_weighted(seeds: &[Seed], rng: &mut Rng) -> usize {
    let total: f64 = seeds.iter().map(|s| s.weight).sum();
    let mut x = (rng.next() >> 11) as f64 / (1u64 << 53) as f64 * total;
    for (i, s) in seeds.iter().enumerate() {
        x -= s.weight;
        if x <= 0.0 {
            return i;
        }
    }
    seeds.len() - 1
}

/// What one case did.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Loaded; the first frame's data was built with this many sanitiser warnings.
    Loaded { warnings: usize },
    /// A typed error, by [`crate::scene::SceneError::kind`].
    Error(&'static str),
    /// The loader or the frame code panicked.
    Panic(String),
}

/// Loads `bytes` and builds the first frame's CPU data (64 x 64).
pub fn run_case(bytes: &[u8], base_dir: Option<&Path>) -> Outcome {
    guarded(|| match load_gltf_slice(bytes, base_dir) {
        Ok(scene) => Outcome::Loaded {
            warnings: first_frame(&scene).1,
        },
        Err(e) => Outcome::Error(e.kind()),
    })
}

/// Runs `f`, turning a panic into [`Outcome::Panic`] with its message.
pub fn guarded(f: impl FnOnce() -> Outcome) -> Outcome {
    std::panic::catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
        Outcome::Panic(
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "(non-string panic)".into()),
        )
    })
}

/// Runs `f` and returns the peak bytes it allocated (0 unless [`PeakAlloc`] is
/// installed). Not meaningful while other threads allocate.
pub fn peak_allocation<R>(f: impl FnOnce() -> R) -> (R, usize) {
    PeakAlloc::begin();
    let r = f();
    (r, PeakAlloc::end())
}

/// The first frame of a loaded scene as a renderer would get it, sanitised; and the
/// number of sanitiser warnings.
pub fn first_frame(scene: &Scene) -> (FrameData, usize) {
    let mut scene = scene.clone();
    scene.add_default_lights();
    let frame = FrameData::from_scene(&scene, 64, 64, ViewSettings::default());
    let (frame, warnings) = crate::render::sanitize_frame(&frame);
    (frame, warnings.len())
}

/// How a run is set up.
#[derive(Clone, Debug)]
pub struct FuzzConfig {
    pub cases: u64,
    pub seed: u64,
    /// A case running longer than this is a hang.
    pub case_timeout: Duration,
    /// A case allocating more than this at its peak is a finding (with [`PeakAlloc`]).
    pub case_memory_limit: usize,
    /// Where reproducers of findings are written (none: not written).
    pub crash_dir: Option<PathBuf>,
    /// Every this many loaded cases, render the frame on the GPU (0: never).
    pub render_every: u64,
}

/// A case that panicked, hung or allocated past the limit.
#[derive(Clone, Debug)]
pub struct Finding {
    pub case: u64,
    pub seed_file: String,
    pub mutations: Vec<&'static str>,
    pub what: String,
    pub reproducer: Option<PathBuf>,
}

/// What a run found.
#[derive(Clone, Debug, Default)]
pub struct FuzzReport {
    pub cases: u64,
    pub loaded: u64,
    /// Typed errors by kind.
    pub errors: BTreeMap<&'static str, u64>,
    /// Cases per mutation name (a case may apply several).
    pub mutations: BTreeMap<&'static str, u64>,
    pub panics: Vec<Finding>,
    pub hangs: Vec<Finding>,
    pub memory: Vec<Finding>,
    /// Frames rendered on the GPU, and errors among them.
    pub rendered: u64,
    pub render_errors: Vec<String>,
    pub sanitizer_warnings: u64,
    pub elapsed: Duration,
    pub slowest_case: Duration,
    /// The largest peak allocation of any case (only with [`PeakAlloc`] installed).
    pub max_case_bytes: Option<usize>,
}

impl FuzzReport {
    pub fn cases_per_second(&self) -> f64 {
        self.cases as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// Panics, hangs and over-limit allocations together.
    pub fn findings(&self) -> usize {
        self.panics.len() + self.hangs.len() + self.memory.len()
    }
}

/// Sets each seed's weight to `1 / sqrt(bytes)`, counting the external files it names,
/// so that small scenes (fast cases) are drawn more often but large ones still get their
/// share. Depends only on the files, so a case stays reproducible from its number.
pub fn calibrate(seeds: &mut [Seed]) {
    for s in seeds.iter_mut() {
        let mut bytes = s.bytes.len() as u64;
        if let Some(doc) = &s.json {
            for key in ["buffers", "images"] {
                for item in doc.get(key).and_then(Value::as_array).into_iter().flatten() {
                    if let Some(uri) = item.get("uri").and_then(Value::as_str)
                        && !uri.starts_with("data:")
                    {
                        bytes += std::fs::metadata(s.base_dir.join(uri)).map_or(0, |m| m.len());
                    }
                }
            }
        }
        s.weight = 1.0 / (bytes.max(1) as f64).sqrt();
    }
}

/// Runs `config.cases` cases on a worker thread, watched for hangs.
pub fn run(seeds: Vec<Seed>, config: &FuzzConfig) -> FuzzReport {
    let mut report = FuzzReport::default();
    if seeds.is_empty() {
        return report;
    }
    let seeds = std::sync::Arc::new(seeds);
    let (job_tx, job_rx) = mpsc::channel::<(u64, bool)>();
    let (res_tx, res_rx) = mpsc::channel::<(Outcome, Duration, usize, Option<String>)>();
    let worker_seeds = seeds.clone();
    let fuzz_seed = config.seed;
    std::thread::Builder::new()
        .name("fuzz-worker".into())
        .spawn(move || {
            let mut gpu: Option<crate::render::HeadlessRenderer> = None;
            let mut gpu_failed = false;
            while let Ok((index, render)) = job_rx.recv() {
                let (s, bytes, _) = make_case(&worker_seeds, fuzz_seed, index);
                let base = worker_seeds[s].base_dir.clone();
                let t = Instant::now();
                PeakAlloc::begin();
                let outcome = run_case(&bytes, Some(&base));
                let peak = PeakAlloc::end();
                let mut render_error = None;
                if render && matches!(outcome, Outcome::Loaded { .. }) && !gpu_failed {
                    render_error = render_case(&bytes, &base, &mut gpu, &mut gpu_failed);
                }
                if res_tx
                    .send((outcome, t.elapsed(), peak, render_error))
                    .is_err()
                {
                    break;
                }
            }
        })
        .expect("spawning the fuzz worker");
    let start = Instant::now();
    let mut loaded_since_render = 0u64;
    for index in 0..config.cases {
        let render = config.render_every > 0 && loaded_since_render + 1 >= config.render_every;
        if job_tx.send((index, render)).is_err() {
            break;
        }
        let finding = |what: String, report_dir: Option<&Path>| {
            let (s, bytes, mutations) = make_case(&seeds, config.seed, index);
            let reproducer = report_dir.and_then(|d| {
                let ext = if bytes.starts_with(b"glTF") {
                    "glb"
                } else {
                    "gltf"
                };
                let p = d.join(format!("seed{}-case{index}.{ext}", config.seed));
                crate::io::write_atomic(&p, &bytes).ok().map(|_| p)
            });
            Finding {
                case: index,
                seed_file: seeds[s].name.clone(),
                mutations,
                what,
                reproducer,
            }
        };
        let (outcome, took, peak, render_error) = match res_rx.recv_timeout(config.case_timeout) {
            Ok(r) => r,
            Err(_) => {
                report.cases += 1;
                report.hangs.push(finding(
                    format!("no result after {:?}", config.case_timeout),
                    config.crash_dir.as_deref(),
                ));
                break; // the worker is stuck; it is left behind
            }
        };
        report.cases += 1;
        report.slowest_case = report.slowest_case.max(took);
        if INSTALLED.load(Ordering::Relaxed) {
            report.max_case_bytes = Some(report.max_case_bytes.unwrap_or(0).max(peak));
            if peak > config.case_memory_limit {
                report.memory.push(finding(
                    format!("peak allocation {} MiB", peak >> 20),
                    config.crash_dir.as_deref(),
                ));
            }
        }
        {
            let (_, _, mutations) = make_case(&seeds, config.seed, index);
            for m in mutations {
                *report.mutations.entry(m).or_default() += 1;
            }
        }
        match outcome {
            Outcome::Loaded { warnings } => {
                report.loaded += 1;
                report.sanitizer_warnings += warnings as u64;
                loaded_since_render = if render { 0 } else { loaded_since_render + 1 };
                if render {
                    report.rendered += 1;
                }
            }
            Outcome::Error(kind) => *report.errors.entry(kind).or_default() += 1,
            Outcome::Panic(msg) => report
                .panics
                .push(finding(msg, config.crash_dir.as_deref())),
        }
        if let Some(e) = render_error {
            report.render_errors.push(format!("case {index}: {e}"));
        }
    }
    report.elapsed = start.elapsed();
    report
}

/// Renders the case's first frame at 64 x 64 on the GPU; an error message if it failed.
fn render_case(
    bytes: &[u8],
    base: &Path,
    gpu: &mut Option<crate::render::HeadlessRenderer>,
    gpu_failed: &mut bool,
) -> Option<String> {
    if gpu.is_none() {
        match crate::render::GpuContext::headless() {
            Ok(ctx) => *gpu = Some(crate::render::HeadlessRenderer::new(&ctx)),
            Err(e) => {
                *gpu_failed = true;
                return Some(format!("no GPU: {e}"));
            }
        }
    }
    let scene = load_gltf_slice(bytes, Some(base)).ok()?;
    let (frame, _) = first_frame(&scene);
    let r = gpu.as_mut()?;
    let out = std::panic::catch_unwind(AssertUnwindSafe(|| r.render(&frame).map(|_| ())));
    match out {
        Ok(Ok(())) => None,
        Ok(Err(e)) => Some(e.to_string()),
        Err(_) => {
            *gpu = None;
            Some("the renderer panicked".into())
        }
    }
}
