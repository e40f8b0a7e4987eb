//! `bake-status DIR`: the shares of a bake that are done, running, missing or stale,
//! and an estimate of the time left from the finished ones.

use super::manifest::SettingsEntry;
use super::merge::{difference, group, matches_scene};
use super::shares::{self, Found, ShareHeader, marker_process_alive};
use super::{
    BakeError, BakeSettings, MANIFEST_FILE, Manifest, Tile, input_hash_with, is_up_to_date,
};
use crate::scene::Scene;
use std::fmt;
use std::path::{Path, PathBuf};

/// One share of the current set.
#[derive(Clone, Debug, PartialEq)]
pub enum ShareState {
    Done {
        tile: Tile,
        texels: usize,
        /// Wall time of the share.
        seconds: f64,
        host: String,
    },
    /// Started (a `.started` marker) and not written.
    Started {
        tile: Tile,
        texels: usize,
        started_unix: f64,
        host: String,
        pid: u32,
        job: Option<String>,
        /// `Some(false)`: the process is gone (failed or cancelled); `Some(true)`: it
        /// runs; `None`: it ran on another host, which cannot be asked.
        alive: Option<bool>,
    },
    /// Neither written nor started.
    Missing { tile: Tile },
}

impl ShareState {
    pub fn tile(&self) -> Tile {
        match self {
            ShareState::Done { tile, .. }
            | ShareState::Started { tile, .. }
            | ShareState::Missing { tile } => *tile,
        }
    }

    pub fn is_done(&self) -> bool {
        matches!(self, ShareState::Done { .. })
    }
}

/// The set of shares the status is about.
#[derive(Clone, Debug, PartialEq)]
pub struct SetStatus {
    pub input_hash: String,
    pub settings: SettingsEntry,
    pub count: u32,
    pub texels_total: usize,
    /// One per share, by index.
    pub shares: Vec<ShareState>,
    /// Seconds until every share not done is done, if they all run at once (from the
    /// finished shares' time per texel); `None` before any share finished.
    pub eta_seconds: Option<f64>,
    /// Share-seconds of work left, the same estimate summed over the shares not done.
    pub work_left_seconds: Option<f64>,
}

impl SetStatus {
    pub fn missing(&self) -> Vec<Tile> {
        self.shares
            .iter()
            .filter(|s| !s.is_done())
            .map(|s| s.tile())
            .collect()
    }
}

/// Files of another bake beside the current set.
#[derive(Clone, Debug, PartialEq)]
pub struct StaleSet {
    pub input_hash: String,
    pub files: Vec<PathBuf>,
    /// How it differs from the current set (settings, or the inputs).
    pub reason: String,
}

/// What `bake-status` reports.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeStatus {
    pub dir: PathBuf,
    /// The directory's manifest holds the finished bake of the current set (or, without
    /// shares, of its own settings; with a scene, checked against it).
    pub merged: bool,
    pub current: Option<SetStatus>,
    pub stale: Vec<StaleSet>,
    pub damaged: Vec<(PathBuf, String)>,
    /// With a scene: no set of shares was baked from it as it is now.
    pub scene_changed: bool,
}

impl BakeStatus {
    /// Every share done, or the bake merged.
    pub fn complete(&self) -> bool {
        self.merged
            || self
                .current
                .as_ref()
                .is_some_and(|c| c.shares.iter().all(ShareState::is_done))
    }
}

/// The status of the bake in `dir`. The current set is, with `scene`, the one whose
/// settings applied to the scene give its input hash, and without, the one holding
/// the newest file; the others are stale.
pub fn bake_status(dir: &Path, scene: Option<&Scene>) -> Result<BakeStatus, BakeError> {
    if !dir.is_dir() {
        return Err(BakeError::Io {
            path: dir.to_path_buf(),
            reason: "not a directory".into(),
        });
    }
    let found = shares::scan(dir)?;
    let sets = group(&found);
    let damaged = found
        .iter()
        .filter_map(|f| match f {
            Found::Damaged { path, reason } => Some((path.clone(), reason.clone())),
            _ => None,
        })
        .collect();
    let mut scene_changed = false;
    let current = match scene {
        Some(scene) => {
            let mut m = None;
            for (i, s) in sets.iter().enumerate() {
                if matches_scene(scene, s)?.0 {
                    m = Some(i);
                    break;
                }
            }
            scene_changed = m.is_none() && !sets.is_empty();
            m
        }
        None => sets
            .iter()
            .enumerate()
            .max_by_key(|(_, s)| {
                s.files
                    .iter()
                    .filter_map(|f| std::fs::metadata(f.path()).and_then(|m| m.modified()).ok())
                    .max()
            })
            .map(|(i, _)| i),
    };
    let manifest: Option<Manifest> = std::fs::read(dir.join(MANIFEST_FILE))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let merged = match (&manifest, current) {
        (Some(_), Some(i)) => is_up_to_date(dir, &sets[i].hash),
        (Some(m), None) => match scene {
            Some(scene) => BakeSettings::from_entry(&m.settings)
                .and_then(|s| input_hash_with(scene, &s, m.probe_settings.as_ref()))
                .is_ok_and(|h| is_up_to_date(dir, &h)),
            None => is_up_to_date(dir, &m.input_hash),
        },
        (None, _) => false,
    };
    let stale = sets
        .iter()
        .enumerate()
        .filter(|(i, _)| Some(*i) != current)
        .map(|(_, s)| StaleSet {
            input_hash: s.hash.clone(),
            files: s.files.iter().map(|f| f.path().to_path_buf()).collect(),
            reason: match current {
                Some(c) => difference(sets[c].settings, s.settings),
                None => "not baked from this scene as it is now".into(),
            },
        })
        .collect();
    let current = current.map(|i| set_status(&sets[i].hash, sets[i].settings, &sets[i].files));
    Ok(BakeStatus {
        dir: dir.to_path_buf(),
        merged,
        current,
        stale,
        damaged,
        scene_changed,
    })
}

fn set_status(hash: &str, settings: &SettingsEntry, files: &[&Found]) -> SetStatus {
    let headers: Vec<&ShareHeader> = files.iter().filter_map(|f| f.header()).collect();
    // The count of the newest-started header; shares split another way are stale-like
    // and show as missing here (merge names the mix).
    let count = headers
        .iter()
        .max_by(|a, b| a.started_unix.total_cmp(&b.started_unix))
        .map_or(1, |h| h.count);
    let texels_total = headers.iter().map(|h| h.texels_total).max().unwrap_or(0);
    let mut shares: Vec<ShareState> = (0..count)
        .map(|index| ShareState::Missing {
            tile: Tile { index, count },
        })
        .collect();
    for f in files {
        let (Some(h), done) = (f.header(), matches!(f, Found::Share { .. })) else {
            continue;
        };
        if h.count != count || h.index >= count {
            continue;
        }
        let slot = &mut shares[h.index as usize];
        if done {
            *slot = ShareState::Done {
                tile: h.tile(),
                texels: h.texels(),
                seconds: h.wall_seconds(),
                host: h.host.clone(),
            };
        } else if !slot.is_done() {
            *slot = ShareState::Started {
                tile: h.tile(),
                texels: h.texels(),
                started_unix: h.started_unix,
                host: h.host.clone(),
                pid: h.pid,
                job: h.job.clone(),
                alive: marker_process_alive(h),
            };
        }
    }
    // Time per texel from the finished shares.
    let (mut secs, mut texels) = (0.0, 0usize);
    for s in &shares {
        if let ShareState::Done {
            texels: t, seconds, ..
        } = s
        {
            secs += seconds;
            texels += t;
        }
    }
    let per_texel = (texels > 0).then(|| secs / texels as f64);
    let now = shares::now_unix();
    let share_texels = |t: Tile| {
        if texels_total == 0 {
            return None;
        }
        let n = texels_total as u64;
        let at = |i: u32| (n * i as u64 / t.count as u64) as usize;
        Some(at(t.index + 1) - at(t.index))
    };
    let (mut eta, mut work) = (0.0f64, 0.0f64);
    let mut known = per_texel.is_some();
    for s in &shares {
        let Some(rate) = per_texel else { break };
        let (tile, running_for) = match s {
            ShareState::Done { .. } => continue,
            ShareState::Started {
                tile,
                started_unix,
                alive,
                ..
            } => (
                *tile,
                (*alive != Some(false)).then(|| (now - started_unix).max(0.0)),
            ),
            ShareState::Missing { tile } => (*tile, None),
        };
        let Some(n) = share_texels(tile) else {
            known = false;
            break;
        };
        let expected = rate * n as f64;
        let left = (expected - running_for.unwrap_or(0.0)).max(0.0);
        eta = eta.max(left);
        work += left;
    }
    SetStatus {
        input_hash: hash.to_string(),
        settings: settings.clone(),
        count,
        texels_total,
        shares,
        eta_seconds: known.then_some(eta),
        work_left_seconds: known.then_some(work),
    }
}

fn clock(unix: f64) -> String {
    let s = unix.max(0.0) as u64 % 86_400;
    format!("{:02}:{:02}:{:02} UTC", s / 3600, s / 60 % 60, s % 60)
}

fn duration(s: f64) -> String {
    if s < 100.0 {
        format!("{s:.1} s")
    } else if s < 6000.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

impl fmt::Display for BakeStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let dir = self.dir.display();
        match &self.current {
            None if self.merged => {
                writeln!(f, "{dir}: merged (manifest.json is complete); no shares")?
            }
            None if self.scene_changed => writeln!(
                f,
                "{dir}: no shares of this scene as it is now (the scene changed since they were baked)"
            )?,
            None => writeln!(f, "{dir}: no shares")?,
            Some(c) => {
                let s = &c.settings;
                writeln!(
                    f,
                    "{dir}: {} share(s) of {} texels, input hash {} ({} texels per unit, {} samples, {} bounces, seed {})",
                    c.count,
                    c.texels_total,
                    super::shares::short(&c.input_hash),
                    s.texels_per_unit,
                    s.samples,
                    s.bounces,
                    s.seed
                )?;
                if self.merged {
                    writeln!(f, "  merged   manifest.json holds this bake")?;
                }
                let done: Vec<&ShareState> = c.shares.iter().filter(|s| s.is_done()).collect();
                let mut times: Vec<f64> = done
                    .iter()
                    .filter_map(|s| match s {
                        ShareState::Done { seconds, .. } => Some(*seconds),
                        _ => None,
                    })
                    .collect();
                times.sort_by(f64::total_cmp);
                write!(f, "  done     {}/{}", done.len(), c.count)?;
                if !done.is_empty() {
                    let list: Vec<String> = done
                        .iter()
                        .map(|s| format!("{}/{}", s.tile().index, c.count))
                        .collect();
                    write!(
                        f,
                        ": {} (median {} per share)",
                        list.join(" "),
                        duration(times[times.len() / 2])
                    )?;
                }
                writeln!(f)?;
                let missing: Vec<&ShareState> = c.shares.iter().filter(|s| !s.is_done()).collect();
                writeln!(f, "  missing  {}/{}", missing.len(), c.count)?;
                for s in &missing {
                    let t = s.tile();
                    match s {
                        ShareState::Started {
                            started_unix,
                            host,
                            pid,
                            job,
                            alive,
                            ..
                        } => {
                            let what = match alive {
                                Some(true) => "running",
                                Some(false) => {
                                    "its process is gone: failed or cancelled, re-run it alone"
                                }
                                None => "no result yet: running, or failed on that host",
                            };
                            let job = job.as_deref().map(|j| format!(", {j}")).unwrap_or_default();
                            writeln!(
                                f,
                                "           {}/{}: started {} on {host} (pid {pid}{job}); {what}",
                                t.index,
                                t.count,
                                clock(*started_unix)
                            )?;
                        }
                        _ => writeln!(f, "           {}/{}: not started", t.index, t.count)?,
                    }
                }
                match (c.eta_seconds, c.work_left_seconds) {
                    _ if missing.is_empty() => writeln!(
                        f,
                        "  ETA      none left{}",
                        if self.merged {
                            ""
                        } else {
                            ": ready for bake-merge"
                        }
                    )?,
                    (Some(eta), Some(work)) => writeln!(
                        f,
                        "  ETA      about {} if the {} share(s) left all run at once ({} of work at the finished shares' pace)",
                        duration(eta),
                        missing.len(),
                        duration(work)
                    )?,
                    _ => writeln!(f, "  ETA      unknown until a share finishes")?,
                }
            }
        }
        if !self.stale.is_empty() {
            let n: usize = self.stale.iter().map(|s| s.files.len()).sum();
            writeln!(
                f,
                "  stale    {n} file(s) of other bakes (bake-merge refuses while their shares are here: remove them, or merge with --discard-stale):"
            )?;
            for s in &self.stale {
                writeln!(
                    f,
                    "           input hash {}: {}",
                    super::shares::short(&s.input_hash),
                    s.reason
                )?;
                for p in &s.files {
                    writeln!(f, "             {}", p.display())?;
                }
            }
        }
        for (p, reason) in &self.damaged {
            writeln!(f, "  damaged  {}: {reason}", p.display())?;
        }
        Ok(())
    }
}
