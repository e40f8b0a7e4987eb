//! A bake split into shares: which share a scheduler's task bakes, the share files
//! under `DIR/shares/`, and the markers that say a share was started.
//!
//! A share `I/N` is the contiguous slice `I` of `N` of the bake's texel order
//! ([`super::BakeJob::tile_range`]); its file `HASH-I-of-N.bin` holds a JSON header
//! (input hash, settings, range, timings, host) and the raw texels. It is written
//! atomically (temporary file, rename), so a file that exists is a whole share. While
//! a share is traced, `HASH-I-of-N.started` (the same header, no texels) says who is
//! baking it; it is removed once the share is written, so a marker without its share
//! is a share that is running, or that failed or was cancelled (`bake-status` tells
//! the two apart on the host that ran it).

use super::manifest::SettingsEntry;
use super::{BakeError, BakeJob, Tile, io_err};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Why `--tile auto` found no share in the environment.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TileEnvError {
    #[error(
        "--tile auto: no scheduler share in the environment: neither SLURM_ARRAY_TASK_ID (a Slurm job array task) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job pod) is set; outside a scheduler pass --tile I/N"
    )]
    NoScheduler,
    #[error(
        "--tile auto: both SLURM_ARRAY_TASK_ID and JOB_COMPLETION_INDEX are set; pass --tile I/N to say which share this is"
    )]
    Ambiguous,
    #[error("--tile auto: {var}={value:?} is not a whole number")]
    NotANumber { var: &'static str, value: String },
    #[error(
        "--tile auto: {var} gives the share index but nothing gives the share count: pass --shares N or set LAMPLIGHT_BAKE_SHARES"
    )]
    NoCount { var: &'static str },
    #[error(
        "--tile auto: the Slurm array starts at task {min}, not 0 (a partial array, e.g. a re-run of one task): give the bake's share count with --shares N or LAMPLIGHT_BAKE_SHARES"
    )]
    PartialArray { min: u32 },
    #[error(
        "--tile auto: the Slurm array has {count} tasks but its last is {max}: submit it as --array=0-{n} (no step, no gaps), or give the share count with --shares N or LAMPLIGHT_BAKE_SHARES",
        n = count.saturating_sub(1)
    )]
    NotContiguous { count: u32, max: u32 },
    #[error("--tile auto: the share count must be at least 1")]
    ZeroCount,
    #[error("--tile auto: {var} is {index}, outside the {count} shares (0..={last})", last = count - 1)]
    OutOfRange {
        var: &'static str,
        index: u32,
        count: u32,
    },
}

/// The share a scheduler's task is to bake, and where it came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SchedulerShare {
    pub tile: Tile,
    /// E.g. "Slurm array job 57, task 2" or "Kubernetes Indexed Job pod, index 2".
    pub source: String,
}

/// [`tile_from_vars`] on the process environment.
pub fn tile_from_env(shares: Option<u32>) -> Result<SchedulerShare, TileEnvError> {
    tile_from_vars(|k| std::env::var(k).ok(), shares)
}

/// The share from a scheduler's variables (`var` looks one up):
///
/// - **Slurm job arrays**: the index is `SLURM_ARRAY_TASK_ID`. The count is `shares`
///   (`--shares`), else `LAMPLIGHT_BAKE_SHARES`, else the array's own size
///   (`SLURM_ARRAY_TASK_COUNT`, or `SLURM_ARRAY_TASK_MAX` + 1), which needs the whole
///   array `--array=0-(N-1)`: a re-run of one task (`--array=2`) must give the count.
/// - **Kubernetes Indexed Jobs**: the index is `JOB_COMPLETION_INDEX`, the count is
///   `shares` or `LAMPLIGHT_BAKE_SHARES` (a pod does not know its Job's completions).
pub fn tile_from_vars(
    var: impl Fn(&str) -> Option<String>,
    shares: Option<u32>,
) -> Result<SchedulerShare, TileEnvError> {
    let num = |name: &'static str| -> Result<Option<u32>, TileEnvError> {
        match var(name) {
            None => Ok(None),
            Some(v) if v.trim().is_empty() => Ok(None),
            Some(v) => v
                .trim()
                .parse::<u32>()
                .map(Some)
                .map_err(|_| TileEnvError::NotANumber {
                    var: name,
                    value: v,
                }),
        }
    };
    let given = match shares {
        Some(n) => Some(n),
        None => num("LAMPLIGHT_BAKE_SHARES")?,
    };
    if given == Some(0) {
        return Err(TileEnvError::ZeroCount);
    }
    let slurm = num("SLURM_ARRAY_TASK_ID")?;
    let k8s = num("JOB_COMPLETION_INDEX")?;
    let (var_name, index, count, source) = match (slurm, k8s) {
        (Some(_), Some(_)) => return Err(TileEnvError::Ambiguous),
        (None, None) => return Err(TileEnvError::NoScheduler),
        (Some(index), None) => {
            let count = match given {
                Some(n) => n,
                None => {
                    let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
                    if min != 0 {
                        return Err(TileEnvError::PartialArray { min });
                    }
                    let max = num("SLURM_ARRAY_TASK_MAX")?;
                    match (num("SLURM_ARRAY_TASK_COUNT")?, max) {
                        (Some(c), Some(m)) if c != m.saturating_add(1) => {
                            return Err(TileEnvError::NotContiguous { count: c, max: m });
                        }
                        (Some(c), _) => c,
                        (None, Some(m)) => m.saturating_add(1),
                        (None, None) => {
                            return Err(TileEnvError::NoCount {
                                var: "SLURM_ARRAY_TASK_ID",
                            });
                        }
                    }
                }
            };
            let job = var("SLURM_ARRAY_JOB_ID")
                .or_else(|| var("SLURM_JOB_ID"))
                .unwrap_or_else(|| "?".into());
            (
                "SLURM_ARRAY_TASK_ID",
                index,
                count,
                format!("Slurm array job {job}, task {index}"),
            )
        }
        (None, Some(index)) => {
            let count = given.ok_or(TileEnvError::NoCount {
                var: "JOB_COMPLETION_INDEX",
            })?;
            (
                "JOB_COMPLETION_INDEX",
                index,
                count,
                format!("Kubernetes Indexed Job pod, index {index}"),
            )
        }
    };
    if count == 0 {
        return Err(TileEnvError::ZeroCount);
    }
    if index >= count {
        return Err(TileEnvError::OutOfRange {
            var: var_name,
            index,
            count,
        });
    }
    Ok(SchedulerShare {
        tile: Tile { index, count },
        source,
    })
}

/// Header of a share file, and the whole of a share's `.started` marker.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShareHeader {
    pub input_hash: String,
    pub settings: SettingsEntry,
    pub index: u32,
    pub count: u32,
    /// The texel range `start..end` of the bake this share covers.
    pub start: usize,
    pub end: usize,
    pub rays: u64,
    /// Tracing time.
    pub seconds: f64,
    /// Covered texels of the whole bake.
    #[serde(default)]
    pub texels_total: usize,
    /// Wall clock (Unix seconds) when the process began the share and when it wrote it.
    #[serde(default)]
    pub started_unix: f64,
    #[serde(default)]
    pub finished_unix: f64,
    #[serde(default)]
    pub host: String,
    #[serde(default)]
    pub pid: u32,
    /// The scheduler's name for the task (Slurm `JOB_TASK`, a pod's name), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job: Option<String>,
}

impl ShareHeader {
    pub(super) fn new(job: &BakeJob, tile: Tile, range: Range<usize>, started: f64) -> Self {
        ShareHeader {
            input_hash: job.input_hash.clone(),
            settings: job.settings.entry(),
            index: tile.index,
            count: tile.count,
            start: range.start,
            end: range.end,
            rays: 0,
            seconds: 0.0,
            texels_total: job.texel_count(),
            started_unix: started,
            finished_unix: 0.0,
            host: hostname(),
            pid: std::process::id(),
            job: job_label(),
        }
    }

    pub fn tile(&self) -> Tile {
        Tile {
            index: self.index,
            count: self.count,
        }
    }

    pub fn texels(&self) -> usize {
        self.end.saturating_sub(self.start)
    }

    /// Wall time of a finished share (its tracing time for shares without clocks).
    pub fn wall_seconds(&self) -> f64 {
        if self.finished_unix > self.started_unix && self.started_unix > 0.0 {
            self.finished_unix - self.started_unix
        } else {
            self.seconds
        }
    }
}

/// This machine's host name.
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .unwrap_or_default()
}

fn job_label() -> Option<String> {
    let v = |k: &str| std::env::var(k).ok().filter(|s| !s.is_empty());
    if let (Some(j), Some(t)) = (v("SLURM_ARRAY_JOB_ID"), v("SLURM_ARRAY_TASK_ID")) {
        return Some(format!("Slurm job {j}_{t}"));
    }
    if let Some(j) = v("SLURM_JOB_ID") {
        return Some(format!("Slurm job {j}"));
    }
    if v("JOB_COMPLETION_INDEX").is_some() {
        return Some(format!("pod {}", hostname()));
    }
    None
}

pub(super) fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

const SHARE_MAGIC: &[u8; 8] = b"LLSHARE1";
/// Directory of the shares inside a bake directory.
pub const SHARES_DIR: &str = "shares";

/// The first 12 characters of an input hash, as in file names and messages (all of a
/// shorter or odd one, as a hand-made header may hold).
pub fn short(hash: &str) -> &str {
    hash.get(..12).unwrap_or(hash)
}

fn stem(hash: &str, tile: Tile) -> String {
    format!("{}-{}-of-{}", short(&hash), tile.index, tile.count)
}

/// `DIR/shares/HASH-I-of-N.bin`.
pub fn share_path(dir: &Path, hash: &str, tile: Tile) -> PathBuf {
    dir.join(SHARES_DIR)
        .join(format!("{}.bin", stem(hash, tile)))
}

/// `DIR/shares/HASH-I-of-N.started`.
pub fn marker_path(dir: &Path, hash: &str, tile: Tile) -> PathBuf {
    dir.join(SHARES_DIR)
        .join(format!("{}.started", stem(hash, tile)))
}

pub(super) fn write_marker(path: &Path, header: &ShareHeader) -> Result<(), BakeError> {
    let json = serde_json::to_vec_pretty(header).map_err(|e| io_err(path, e))?;
    crate::io::write_atomic(path, &json).map_err(|e| io_err(path, e))
}

pub fn read_marker(path: &Path) -> Result<ShareHeader, BakeError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| BakeError::Share(format!("{}: {e}", path.display())))
}

/// Writes a finished share atomically; sets its `finished_unix`.
pub(super) fn write_share(
    path: &Path,
    header: &mut ShareHeader,
    values: &[[f32; 4]],
) -> Result<(), BakeError> {
    header.finished_unix = now_unix();
    let json = serde_json::to_vec(&header).map_err(|e| io_err(path, e))?;
    let mut bytes = Vec::with_capacity(16 + json.len() + values.len() * 16);
    bytes.extend_from_slice(SHARE_MAGIC);
    bytes.extend_from_slice(&(json.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&json);
    for v in values {
        for c in v {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    crate::io::write_atomic(path, &bytes).map_err(|e| io_err(path, e))
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<(ShareHeader, usize), BakeError> {
    let bad = |r: &str| BakeError::Share(format!("{}: {r}", path.display()));
    if bytes.len() < 16 || &bytes[..8] != SHARE_MAGIC {
        return Err(bad("not a lamplight bake share"));
    }
    let len = u64::from_le_bytes(bytes[8..16].try_into().unwrap()) as usize;
    let body = &bytes[16..];
    if len > body.len() {
        return Err(bad("truncated header"));
    }
    let header: ShareHeader =
        serde_json::from_slice(&body[..len]).map_err(|e| bad(&e.to_string()))?;
    if header.end < header.start {
        return Err(bad("bad range"));
    }
    Ok((header, 16 + len))
}

/// Reads a share's header only (and checks the file's length against its range).
pub fn read_share_header(path: &Path) -> Result<ShareHeader, BakeError> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let size = f.metadata().map_err(|e| io_err(path, e))?.len() as usize;
    let mut head = vec![0u8; 16];
    f.read_exact(&mut head)
        .map_err(|_| BakeError::Share(format!("{}: not a lamplight bake share", path.display())))?;
    let len = if &head[..8] == SHARE_MAGIC {
        u64::from_le_bytes(head[8..16].try_into().unwrap()) as usize
    } else {
        0
    };
    if len > size.saturating_sub(16) {
        return Err(BakeError::Share(format!(
            "{}: truncated header",
            path.display()
        )));
    }
    head.resize(16 + len, 0);
    f.read_exact(&mut head[16..]).map_err(|e| io_err(path, e))?;
    let (header, at) = parse_header(path, &head)?;
    let want = at + header.texels() * 16;
    if size != want {
        return Err(BakeError::Share(format!(
            "{}: holds {} bytes, its range of {} texels needs {want}",
            path.display(),
            size,
            header.texels()
        )));
    }
    Ok(header)
}

/// Reads a whole share.
pub fn read_share(path: &Path) -> Result<(ShareHeader, Vec<[f32; 4]>), BakeError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let (header, at) = parse_header(path, &bytes)?;
    let data = &bytes[at..];
    let n = header.texels();
    if data.len() != n * 16 {
        return Err(BakeError::Share(format!(
            "{}: holds {} bytes of texels, its range needs {}",
            path.display(),
            data.len(),
            n * 16
        )));
    }
    let values = data
        .chunks_exact(16)
        .map(|c| {
            std::array::from_fn(|k| f32::from_le_bytes(c[k * 4..k * 4 + 4].try_into().unwrap()))
        })
        .collect();
    Ok((header, values))
}

/// One file found under `DIR/shares/`.
#[derive(Clone, Debug)]
pub enum Found {
    /// A finished share.
    Share { path: PathBuf, header: ShareHeader },
    /// A `.started` marker: the share began and has not been written.
    Started { path: PathBuf, header: ShareHeader },
    /// A file that should be a share or a marker and cannot be read.
    Damaged { path: PathBuf, reason: String },
}

impl Found {
    pub fn header(&self) -> Option<&ShareHeader> {
        match self {
            Found::Share { header, .. } | Found::Started { header, .. } => Some(header),
            Found::Damaged { .. } => None,
        }
    }

    pub fn path(&self) -> &Path {
        match self {
            Found::Share { path, .. }
            | Found::Started { path, .. }
            | Found::Damaged { path, .. } => path,
        }
    }
}

/// Every share and marker under `DIR/shares/`, sorted by name (none when the folder does
/// not exist). Temporary files of interrupted writes are ignored.
pub fn scan(dir: &Path) -> Result<Vec<Found>, BakeError> {
    let share_dir = dir.join(SHARES_DIR);
    let entries = match std::fs::read_dir(&share_dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err(&share_dir, e)),
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    paths.sort();
    let mut out = Vec::new();
    for path in paths {
        let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
        let found = match ext.as_deref() {
            Some("bin") => match read_share_header(&path) {
                Ok(header) => Found::Share { path, header },
                Err(e) => Found::Damaged {
                    path,
                    reason: e.to_string(),
                },
            },
            Some("started") => match read_marker(&path) {
                Ok(header) => Found::Started { path, header },
                Err(e) => Found::Damaged {
                    path,
                    reason: e.to_string(),
                },
            },
            _ => continue,
        };
        out.push(found);
    }
    Ok(out)
}

/// Whether the process a marker names is alive: `Some` only on the host that wrote it.
pub fn marker_process_alive(h: &ShareHeader) -> Option<bool> {
    if h.host.is_empty() || h.host != hostname() || h.pid == 0 {
        return None;
    }
    let cmdline = std::fs::read(format!("/proc/{}/cmdline", h.pid));
    Some(cmdline.is_ok_and(|c| String::from_utf8_lossy(&c).contains("lamplight")))
}
