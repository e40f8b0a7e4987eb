//! `bake-merge`: joins a complete set of shares into the finished bake, or refuses
//! with the reason. It never guesses: a share missing, shares of another version of
//! the scene or of other settings beside the set, a set split two ways, a damaged
//! share — each is a [`MergeError`] and nothing is written.

use super::shares::{self, Found, ShareHeader};
use super::{
    BakeError, BakeJob, BakeReport, BakeSettings, MANIFEST_FILE, Manifest, RawTexels, Tile,
    input_hash_of, is_up_to_date, write_output,
};
use crate::scene::Scene;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Why shares were not merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    #[error(
        "no bake shares in {dir}: bake them first with `lamplight bake --tile I/N` (or --tile auto)"
    )]
    NoShares { dir: PathBuf },
    #[error(
        "cannot merge {dir}: missing shares {} ({} of {count}); re-run {} alone with the same flags (`lamplight bake --tile {}/{count}`, or on Slurm `sbatch --array={}` with LAMPLIGHT_BAKE_SHARES={count}), then merge again",
        missing.iter().map(|i| format!("{i}/{count}")).collect::<Vec<_>>().join(", "),
        missing.len(),
        if missing.len() == 1 { "it" } else { "them" },
        if missing.len() == 1 { missing[0].to_string() } else { "I".to_string() },
        missing.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(",")
    )]
    MissingShares {
        dir: PathBuf,
        count: u32,
        missing: Vec<u32>,
    },
    #[error(
        "cannot merge {dir}: its shares were baked from other inputs than this scene ({}); the scene changed since, or this is another scene: bake the shares again",
        describe_hashes(found)
    )]
    OtherInputs {
        dir: PathBuf,
        /// Per set: its input hash and the hash this scene gives under its settings.
        found: Vec<(String, String)>,
    },
    #[error(
        "cannot merge {dir}: beside the shares of this bake (input hash {}) lie {} share file(s) of other bakes: {}; remove them (they are listed by `lamplight bake-status`) or merge with --discard-stale",
        super::shares::short(&current),
        files.len(),
        reasons.join("; ")
    )]
    StaleShares {
        dir: PathBuf,
        current: String,
        files: Vec<PathBuf>,
        /// Per other set, how it differs.
        reasons: Vec<String>,
    },
    #[error(
        "cannot merge {dir}: {} sets of shares match this scene under different settings ({}): remove the ones not wanted",
        sets.len(),
        sets.join("; ")
    )]
    Ambiguous { dir: PathBuf, sets: Vec<String> },
    #[error(
        "cannot merge {dir}: the shares of input hash {} split the bake both {a} and {b} ways; remove one set",
        super::shares::short(&hash)
    )]
    MixedCounts {
        dir: PathBuf,
        hash: String,
        a: u32,
        b: u32,
    },
    #[error("cannot merge: share {path} is damaged ({reason}); delete it and re-run that share")]
    Damaged { path: PathBuf, reason: String },
    #[error(
        "cannot merge: share {path} covers texels {got_start}..{got_end}, its place in the bake is {want_start}..{want_end}; delete it and re-run that share"
    )]
    WrongRange {
        path: PathBuf,
        got_start: usize,
        got_end: usize,
        want_start: usize,
        want_end: usize,
    },
}

fn describe_hashes(found: &[(String, String)]) -> String {
    found
        .iter()
        .map(|(had, want)| {
            format!(
                "shares of input hash {}, this scene gives {}",
                super::shares::short(&had),
                super::shares::short(&want)
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// How [`merge_dir_with`] treats shares of other bakes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MergeOptions {
    /// Delete share files of other bakes (other inputs or settings) instead of refusing.
    /// The set to merge must still be the only one that matches the scene.
    pub discard_stale: bool,
}

/// One input hash's files.
pub(super) struct ShareSet<'a> {
    pub hash: String,
    pub settings: &'a super::manifest::SettingsEntry,
    pub files: Vec<&'a Found>,
}

/// Groups the found files by input hash, in the order first seen.
pub(super) fn group(found: &[Found]) -> Vec<ShareSet<'_>> {
    let mut order: Vec<String> = Vec::new();
    let mut by: BTreeMap<String, Vec<&Found>> = BTreeMap::new();
    for f in found {
        if let Some(h) = f.header() {
            if !by.contains_key(&h.input_hash) {
                order.push(h.input_hash.clone());
            }
            by.entry(h.input_hash.clone()).or_default().push(f);
        }
    }
    order
        .into_iter()
        .map(|hash| {
            let files = by.remove(&hash).unwrap_or_default();
            let settings = &files[0].header().expect("grouped by header").settings;
            ShareSet {
                hash,
                settings,
                files,
            }
        })
        .collect()
}

/// Whether a set's settings, applied to `scene`, give the set's input hash.
pub(super) fn matches_scene(scene: &Scene, set: &ShareSet) -> Result<(bool, String), BakeError> {
    let settings = BakeSettings::from_entry(set.settings)?;
    let hash = input_hash_of(scene, &settings)?;
    Ok((hash == set.hash, hash))
}

/// How the settings of `other` differ from `current`'s (or that the inputs do).
pub(super) fn difference(
    current: &super::manifest::SettingsEntry,
    other: &super::manifest::SettingsEntry,
) -> String {
    let (a, b) = (
        serde_json::to_value(current).unwrap_or_default(),
        serde_json::to_value(other).unwrap_or_default(),
    );
    let mut diffs = Vec::new();
    if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
        for (k, va) in a {
            if let Some(vb) = b.get(k)
                && va != vb
            {
                diffs.push(format!("{k} {vb} (this bake: {va})"));
            }
        }
    }
    if diffs.is_empty() {
        "the same settings, other inputs (the scene changed)".into()
    } else {
        format!("other settings: {}", diffs.join(", "))
    }
}

/// [`merge_dir_with`] with the default (strict) options.
pub fn merge_dir(scene: &Scene, dir: &Path) -> Result<(BakeReport, Vec<String>), BakeError> {
    merge_dir_with(scene, dir, MergeOptions::default())
}

/// Joins the shares under `dir/shares/` into the finished bake (identical to a
/// single-process bake with the same settings), then removes them. The set merged is
/// the one whose settings, applied to `scene`, give its input hash. Refuses
/// ([`MergeError`]) when that set is incomplete, when other sets lie beside it (unless
/// `opts.discard_stale`), when no set or several match the scene, or when a share is
/// damaged; nothing is written then. When the directory already holds the finished
/// bake for the shares' (or, without shares, the manifest's) settings, it is up to date.
pub fn merge_dir_with(
    scene: &Scene,
    dir: &Path,
    opts: MergeOptions,
) -> Result<(BakeReport, Vec<String>), BakeError> {
    let found = shares::scan(dir)?;
    let up_to_date = || BakeReport::UpToDate {
        manifest: dir.join(MANIFEST_FILE),
    };
    let sets = group(&found);
    if !found.iter().any(|f| matches!(f, Found::Share { .. })) {
        // Already merged (the shares are removed then)?
        if let Some(m) = std::fs::read(dir.join(MANIFEST_FILE))
            .ok()
            .and_then(|b| serde_json::from_slice::<Manifest>(&b).ok())
            && let Ok(s) = BakeSettings::from_entry(&m.settings)
            && let Ok(h) = input_hash_of(scene, &s)
            && is_up_to_date(dir, &h)
        {
            return Ok((up_to_date(), Vec::new()));
        }
        if sets.is_empty()
            && let Some(Found::Damaged { path, reason }) = found.first()
        {
            return Err(MergeError::Damaged {
                path: path.clone(),
                reason: reason.clone(),
            }
            .into());
        }
        if sets.is_empty() {
            return Err(MergeError::NoShares {
                dir: dir.to_path_buf(),
            }
            .into());
        }
    }
    let mut matching = Vec::new();
    let mut foreign = Vec::new();
    for (i, set) in sets.iter().enumerate() {
        let (ok, hash) = matches_scene(scene, set)?;
        if ok {
            matching.push(i);
        } else {
            foreign.push((set.hash.clone(), hash));
        }
    }
    let current = match matching.as_slice() {
        [] => {
            return Err(MergeError::OtherInputs {
                dir: dir.to_path_buf(),
                found: foreign,
            }
            .into());
        }
        [one] => &sets[*one],
        many => {
            return Err(MergeError::Ambiguous {
                dir: dir.to_path_buf(),
                sets: many
                    .iter()
                    .map(|&i| {
                        let s = &sets[i];
                        format!(
                            "input hash {}: samples {}, bounces {}, seed {}, {} texels per unit",
                            super::shares::short(&s.hash),
                            s.settings.samples,
                            s.settings.bounces,
                            s.settings.seed,
                            s.settings.texels_per_unit
                        )
                    })
                    .collect(),
            }
            .into());
        }
    };
    // A finished bake of these inputs makes any left-over shares of it moot.
    if is_up_to_date(dir, &current.hash) && sets.len() == 1 {
        remove_set(current);
        return Ok((up_to_date(), Vec::new()));
    }
    // Other bakes' finished shares block the merge; their markers alone (a cancelled
    // run) do not.
    let stale: Vec<&ShareSet> = sets
        .iter()
        .filter(|s| s.hash != current.hash)
        .filter(|s| s.files.iter().any(|f| matches!(f, Found::Share { .. })))
        .collect();
    let damaged: Vec<&Found> = found
        .iter()
        .filter(|f| matches!(f, Found::Damaged { .. }))
        .collect();
    if let Some(Found::Damaged { path, reason }) = damaged.first() {
        return Err(MergeError::Damaged {
            path: path.clone(),
            reason: reason.clone(),
        }
        .into());
    }
    if !stale.is_empty() && !opts.discard_stale {
        return Err(MergeError::StaleShares {
            dir: dir.to_path_buf(),
            current: current.hash.clone(),
            files: stale
                .iter()
                .flat_map(|s| s.files.iter().map(|f| f.path().to_path_buf()))
                .collect(),
            reasons: stale
                .iter()
                .map(|s| {
                    format!(
                        "{} file(s) of input hash {}, {}",
                        s.files.len(),
                        super::shares::short(&s.hash),
                        difference(current.settings, s.settings)
                    )
                })
                .collect(),
        }
        .into());
    }
    // The current set: one count, every share present.
    let done: Vec<(&Path, &ShareHeader)> = current
        .files
        .iter()
        .filter_map(|f| match f {
            Found::Share { path, header } => Some((path.as_path(), header)),
            _ => None,
        })
        .collect();
    let count = current.files[0].header().expect("grouped").count;
    if let Some(h) = current
        .files
        .iter()
        .filter_map(|f| f.header())
        .find(|h| h.count != count)
    {
        return Err(MergeError::MixedCounts {
            dir: dir.to_path_buf(),
            hash: current.hash.clone(),
            a: count,
            b: h.count,
        }
        .into());
    }
    let mut have: Vec<Option<&Path>> = vec![None; count as usize];
    for (p, h) in &done {
        if let Some(slot) = have.get_mut(h.index as usize) {
            *slot = Some(p);
        }
    }
    let missing: Vec<u32> = (0..count).filter(|&i| have[i as usize].is_none()).collect();
    if !missing.is_empty() {
        return Err(MergeError::MissingShares {
            dir: dir.to_path_buf(),
            count,
            missing,
        }
        .into());
    }
    let settings = BakeSettings::from_entry(current.settings)?;
    let job = BakeJob::new(scene, &settings)?;
    let mut values = Vec::with_capacity(job.texel_count());
    let (mut rays, mut seconds) = (0, 0.0);
    for (i, p) in have.iter().enumerate() {
        let p = p.expect("none missing");
        let (h, v) = shares::read_share(p).map_err(|e| MergeError::Damaged {
            path: p.to_path_buf(),
            reason: e.to_string(),
        })?;
        let want = job.tile_range(Tile {
            index: i as u32,
            count,
        });
        if (h.start, h.end) != (want.start, want.end) || h.input_hash != job.input_hash {
            return Err(MergeError::WrongRange {
                path: p.to_path_buf(),
                got_start: h.start,
                got_end: h.end,
                want_start: want.start,
                want_end: want.end,
            }
            .into());
        }
        values.extend_from_slice(&v);
        rays += h.rays;
        seconds += h.seconds;
    }
    let out = job.finish(&RawTexels {
        start: 0,
        values,
        rays,
        seconds,
    })?;
    let report = write_output(dir, out)?;
    remove_set(current);
    if opts.discard_stale {
        for s in sets.iter().filter(|s| s.hash != current.hash) {
            remove_set(s);
        }
    }
    Ok((report, job.warnings.clone()))
}

fn remove_set(set: &ShareSet) {
    for f in &set.files {
        let _ = std::fs::remove_file(f.path());
    }
}
