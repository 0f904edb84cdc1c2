//! What the host seals uploads with: a signing key, and the record of the counters it
//! has sealed with that key.
//!
//! A board reports the last counter it accepted (`ParamId::UploadCounter`), and the
//! next sealed upload must carry a higher one. The report comes over an
//! unauthenticated bus, so the host does not take it on trust:
//! - a counter at or past [`COUNTER_CEILING`] is refused instead of signed (signing
//!   `u32::MAX`, after a spoofed report of `u32::MAX - 1`, would make the board refuse
//!   every later upload for good; at one upload a second a real board takes 68 years
//!   to reach the ceiling);
//! - with a [`CounterRecord`] of the counters this host sealed before, a report more
//!   than [`MAX_COUNTER_JUMP`] past the record is refused (a spoofed answer, or
//!   another host signing with the same key), and a report below it (a board whose
//!   counter lives in RAM and was reset) is sealed past the record, so the host
//!   never signs the same counter twice for a board and target;
//! - the record is written, atomically and synced, before the sealed content leaves
//!   the host: a host that dies mid-upload has still used up that counter;
//! - host processes sharing a record file take turns: each seal holds the file's lock
//!   (`counters.json.lock` beside it) while it reads the record again, chooses the
//!   counter and writes it, so two processes never sign the same counter.
//!
//! A board the record does not know yet is taken at its word (up to the ceiling):
//! trust on first use, per key, board and target.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use protocol::NodeId;
use protocol::auth::SigningKey;
use protocol::messages::BulkTarget;
use serde::{Deserialize, Serialize};

/// The highest counter a board may plausibly report, and the highest the host signs.
pub const COUNTER_CEILING: u32 = 1 << 31;

/// The largest step a board's report may take past the last counter this host sealed
/// for it. A spoofer inside the bound can waste at most this many counters per
/// upload: two million uploads before the ceiling.
pub const MAX_COUNTER_JUMP: u32 = 1_000;

/// Why the host will not seal, or could not record, a counter.
#[derive(Debug, thiserror::Error)]
pub enum CounterError {
    /// The report is at or past the ceiling.
    #[error(
        "the board reports upload counter {reported}, past the plausible {COUNTER_CEILING}: \
         a spoofed or corrupted answer, nothing sealed"
    )]
    Implausible {
        /// The counter the board reported.
        reported: u32,
    },
    /// The report is too far past the record.
    #[error(
        "the board reports upload counter {reported}, more than {MAX_COUNTER_JUMP} past the \
         {recorded} this host last sealed for it: a spoofed answer or another host signing \
         with this key, nothing sealed"
    )]
    Jump {
        /// The counter the board reported.
        reported: u32,
        /// The last counter the record holds for the board and target.
        recorded: u32,
    },
    /// The record file could not be read, parsed or written.
    #[error("counter record {path}: {reason}")]
    Record {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

/// Why an upload could not be sealed.
#[derive(Debug, thiserror::Error)]
pub enum SealFailure {
    /// No counter to seal with.
    #[error(transparent)]
    Counter(#[from] CounterError),
    /// The content could not be signed.
    #[error("{0}")]
    Sign(#[from] protocol::auth::SealError),
}

/// One record entry: the last counter sealed with a key for a board and target.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct Entry {
    /// The key id ([`protocol::auth::PublicKey::key_id`]), 8 hex digits.
    key: String,
    /// The board's node id.
    node: u8,
    /// `plan` or `firmware`.
    target: String,
    /// The last counter sealed.
    counter: u32,
}

/// The file form: one entry per key, board and target.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RecordFile {
    counters: Vec<Entry>,
}

type EntryKey = (String, u8, &'static str);

/// The counters this host has sealed, per key, board and target: in memory only
/// ([`CounterRecord::in_memory`], one process) or kept in a JSON file
/// ([`CounterRecord::open`]).
#[derive(Debug, Default)]
pub struct CounterRecord {
    path: Option<PathBuf>,
    last: BTreeMap<EntryKey, u32>,
}

fn target_name(target: BulkTarget) -> &'static str {
    match target {
        BulkTarget::Plan => "plan",
        BulkTarget::Firmware => "firmware",
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl CounterRecord {
    /// A record that lives as long as this value (the simulated boards of one run).
    pub fn in_memory() -> Self {
        CounterRecord::default()
    }

    /// The record kept in `path`: read now if the file exists, written on every seal.
    /// A file that does not parse is an error, never silently replaced.
    pub fn open(path: &Path) -> Result<Self, CounterError> {
        Ok(CounterRecord {
            path: Some(path.to_path_buf()),
            last: read_entries(path)?,
        })
    }

    /// Hold the record file's lock (released when the guard drops) and merge what
    /// other processes wrote meanwhile (the higher counter wins). `None` for a record
    /// in memory.
    fn lock(&mut self) -> Result<Option<std::fs::File>, CounterError> {
        let Some(path) = self.path.clone() else {
            return Ok(None);
        };
        let err = |reason: String| record_error(&path, reason);
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        }
        let mut lock_path = path.as_os_str().to_owned();
        lock_path.push(".lock");
        let guard = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(PathBuf::from(lock_path))
            .map_err(|e| err(e.to_string()))?;
        guard.lock().map_err(|e| err(e.to_string()))?;
        for (key, counter) in read_entries(&path)? {
            let c = self.last.entry(key).or_insert(counter);
            *c = (*c).max(counter);
        }
        Ok(Some(guard))
    }

    /// The last counter sealed with the key `key_id` for `node` and `target`.
    pub fn last(&self, key_id: [u8; 4], node: NodeId, target: BulkTarget) -> Option<u32> {
        self.last
            .get(&(hex(&key_id), node.raw(), target_name(target)))
            .copied()
    }

    /// Note `counter` as sealed and save the record (temporary file, then rename, so
    /// a failure leaves the old record whole).
    fn note(
        &mut self,
        key_id: [u8; 4],
        node: NodeId,
        target: BulkTarget,
        counter: u32,
    ) -> Result<(), CounterError> {
        let key = (hex(&key_id), node.raw(), target_name(target));
        let previous = self.last.insert(key.clone(), counter);
        let saved = self.save();
        if saved.is_err() {
            match previous {
                Some(c) => self.last.insert(key, c),
                None => self.last.remove(&key),
            };
        }
        saved
    }

    fn save(&self) -> Result<(), CounterError> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        let err = |reason: String| record_error(path, reason);
        let file = RecordFile {
            counters: self
                .last
                .iter()
                .map(|((key, node, target), &counter)| Entry {
                    key: key.clone(),
                    node: *node,
                    target: (*target).to_string(),
                    counter,
                })
                .collect(),
        };
        let text = serde_json::to_string_pretty(&file).map_err(|e| err(e.to_string()))?;
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(format!(".{}.tmp", std::process::id()));
        let tmp = PathBuf::from(tmp);
        let written = (|| {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)?;
            // The rename itself survives a power cut once the directory is synced.
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::File::open(dir)?.sync_all()?;
            }
            Ok::<(), std::io::Error>(())
        })();
        written.map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            err(e.to_string())
        })
    }
}

/// The record file `path` could not be read, parsed or written, and why.
fn record_error(path: &Path, reason: String) -> CounterError {
    CounterError::Record {
        path: path.display().to_string(),
        reason,
    }
}

/// The entries of the record file `path` (none when it does not exist).
fn read_entries(path: &Path) -> Result<BTreeMap<EntryKey, u32>, CounterError> {
    let err = |reason: String| record_error(path, reason);
    let mut last = BTreeMap::new();
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(last),
        Err(e) => return Err(err(e.to_string())),
    };
    let file: RecordFile = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
    for (i, e) in file.counters.into_iter().enumerate() {
        let target = match e.target.as_str() {
            "plan" => "plan",
            "firmware" => "firmware",
            other => {
                return Err(err(format!(
                    "counters[{i}].target: expected \"plan\" or \"firmware\", found \"{other}\""
                )));
            }
        };
        if e.key.len() != 8 || !e.key.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(err(format!(
                "counters[{i}].key: expected a key id of 8 hex digits, found \"{}\"",
                e.key
            )));
        }
        let key = (e.key.to_ascii_lowercase(), e.node, target);
        if last.insert(key, e.counter).is_some() {
            return Err(err(format!(
                "counters[{i}]: a second entry for key {}, node {:#04x}, {target}",
                e.key, e.node
            )));
        }
    }
    Ok(last)
}

/// A signing key and the record of the counters sealed with it.
#[derive(Debug)]
pub struct Sealer {
    key: SigningKey,
    record: CounterRecord,
}

impl Sealer {
    /// Sealing with `key`, counters recorded in memory only.
    pub fn new(key: SigningKey) -> Self {
        Sealer::with_record(key, CounterRecord::in_memory())
    }

    /// Sealing with `key`, counters kept in `record`.
    pub fn with_record(key: SigningKey, record: CounterRecord) -> Self {
        Sealer { key, record }
    }

    /// The signing key.
    pub fn key(&self) -> &SigningKey {
        &self.key
    }

    /// The counter the next `target` upload to `node` is sealed with, given the
    /// board's report of its last accepted one (see the module docs).
    pub fn next_counter(
        &self,
        node: NodeId,
        target: BulkTarget,
        reported: u32,
    ) -> Result<u32, CounterError> {
        if reported >= COUNTER_CEILING {
            return Err(CounterError::Implausible { reported });
        }
        let recorded = self
            .record
            .last(self.key.public_key().key_id(), node, target);
        let last = match recorded {
            Some(recorded) if reported > recorded.saturating_add(MAX_COUNTER_JUMP) => {
                return Err(CounterError::Jump { reported, recorded });
            }
            Some(recorded) => recorded.max(reported),
            None => reported,
        };
        if last >= COUNTER_CEILING {
            return Err(CounterError::Implausible { reported: last });
        }
        Ok(last + 1)
    }

    /// Seal `content` for `node` and `target` with the next counter after `reported`,
    /// recording that counter first: the counter and `content || trailer`.
    pub fn seal(
        &mut self,
        target: BulkTarget,
        node: NodeId,
        reported: u32,
        content: &[u8],
    ) -> Result<(u32, Vec<u8>), SealFailure> {
        let _lock = self.record.lock()?;
        let counter = self.next_counter(node, target, reported)?;
        let sealed = protocol::auth::seal(&self.key, target, node, counter, content)?;
        self.record
            .note(self.key.public_key().key_id(), node, target, counter)?;
        Ok((counter, sealed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> NodeId {
        NodeId::new(0x11).unwrap()
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("host-ops-sealer-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn the_host_never_signs_past_the_ceiling() {
        let s = Sealer::new(SigningKey::dev());
        assert_eq!(s.next_counter(node(), BulkTarget::Plan, 0).unwrap(), 1);
        assert_eq!(
            s.next_counter(node(), BulkTarget::Plan, COUNTER_CEILING - 1)
                .unwrap(),
            COUNTER_CEILING
        );
        for reported in [COUNTER_CEILING, u32::MAX - 1, u32::MAX] {
            assert!(matches!(
                s.next_counter(node(), BulkTarget::Plan, reported),
                Err(CounterError::Implausible { reported: r }) if r == reported
            ));
        }
    }

    #[test]
    fn a_reset_board_is_sealed_past_the_record_and_a_jump_is_refused() {
        let mut s = Sealer::new(SigningKey::dev());
        let plan = [1u8, 2, 3];
        let (c, sealed) = s.seal(BulkTarget::Plan, node(), 6, &plan).unwrap();
        assert_eq!(c, 7);
        // The sealed content opens with that counter on a board that accepted 6.
        let key = SigningKey::dev().public_key();
        let opened = protocol::auth::open(&key, BulkTarget::Plan, node(), 6, &sealed).unwrap();
        assert_eq!(opened.counter, 7);
        // The board lost its counter (RAM, reset): the host does not sign 1 again.
        assert_eq!(s.seal(BulkTarget::Plan, node(), 0, &plan).unwrap().0, 8);
        // Up to the bound past the record is taken (another session's uploads)...
        assert_eq!(
            s.next_counter(node(), BulkTarget::Plan, 8 + MAX_COUNTER_JUMP)
                .unwrap(),
            8 + MAX_COUNTER_JUMP + 1
        );
        // ...one more is not.
        assert!(matches!(
            s.next_counter(node(), BulkTarget::Plan, 8 + MAX_COUNTER_JUMP + 1),
            Err(CounterError::Jump { recorded: 8, .. })
        ));
        // Another target, board or key is a record of its own.
        assert_eq!(
            s.next_counter(node(), BulkTarget::Firmware, 5_000).unwrap(),
            5_001
        );
        let other = NodeId::new(0x12).unwrap();
        assert_eq!(
            s.next_counter(other, BulkTarget::Plan, 5_000).unwrap(),
            5_001
        );
    }

    #[test]
    fn the_record_file_survives_the_process_and_is_written_before_the_upload() {
        let dir = temp_dir("file");
        let path = dir.join("state").join("counters.json");
        let key = SigningKey::dev();
        let mut s = Sealer::with_record(key.clone(), CounterRecord::open(&path).unwrap());
        s.seal(BulkTarget::Plan, node(), 41, b"plan").unwrap();
        s.seal(BulkTarget::Firmware, node(), 2, b"image").unwrap();
        let reopened = CounterRecord::open(&path).unwrap();
        let id = key.public_key().key_id();
        assert_eq!(reopened.last(id, node(), BulkTarget::Plan), Some(42));
        assert_eq!(reopened.last(id, node(), BulkTarget::Firmware), Some(3));
        // A second host process with the record refuses the spoofed jump.
        let s2 = Sealer::with_record(key, reopened);
        assert!(matches!(
            s2.next_counter(node(), BulkTarget::Plan, 42 + MAX_COUNTER_JUMP + 1),
            Err(CounterError::Jump { recorded: 42, .. })
        ));
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        let mut names: Vec<_> = names
            .into_iter()
            .map(|n| n.into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(
            names,
            ["counters.json", "counters.json.lock"],
            "no temporary file left"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn two_hosts_sharing_a_record_file_never_sign_the_same_counter() {
        let dir = temp_dir("shared");
        let path = dir.join("counters.json");
        // Both open the record before either seals (two host processes).
        let mut a = Sealer::with_record(SigningKey::dev(), CounterRecord::open(&path).unwrap());
        let mut b = Sealer::with_record(SigningKey::dev(), CounterRecord::open(&path).unwrap());
        let (ca, _) = a.seal(BulkTarget::Plan, node(), 6, b"plan").unwrap();
        // B's board reports the stale 6 too (its counter lives in RAM): B still
        // seals past what A sealed, and A's entry is not overwritten with a lower one.
        let (cb, _) = b.seal(BulkTarget::Plan, node(), 6, b"plan").unwrap();
        let (ca2, _) = a.seal(BulkTarget::Plan, node(), 6, b"plan").unwrap();
        assert_eq!((ca, cb, ca2), (7, 8, 9));
        let id = SigningKey::dev().public_key().key_id();
        let reopened = CounterRecord::open(&path).unwrap();
        assert_eq!(reopened.last(id, node(), BulkTarget::Plan), Some(9));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_damaged_record_is_an_error_that_names_the_file_and_the_entry() {
        let dir = temp_dir("damaged");
        let path = dir.join("counters.json");
        for (text, says) in [
            ("{", "EOF"),
            (
                r#"{"counters":[{"key":"d75a9801","node":17,"target":"boot","counter":1}]}"#,
                "counters[0].target",
            ),
            (
                r#"{"counters":[{"key":"d75a98","node":17,"target":"plan","counter":1}]}"#,
                "counters[0].key",
            ),
            (
                r#"{"counters":[{"key":"d75a9801","node":17,"target":"plan","counter":1},
                               {"key":"d75a9801","node":17,"target":"plan","counter":2}]}"#,
                "counters[1]: a second entry",
            ),
        ] {
            std::fs::write(&path, text).unwrap();
            let e = CounterRecord::open(&path).unwrap_err().to_string();
            assert!(e.contains("counters.json") && e.contains(says), "{e}");
            // The damaged file is left as it was.
            assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_record_that_cannot_be_written_seals_nothing_and_keeps_the_old_counter() {
        let dir = temp_dir("unwritable");
        let sub = dir.join("sub");
        let mut s = Sealer::with_record(
            SigningKey::dev(),
            CounterRecord::open(&sub.join("counters.json")).unwrap(),
        );
        // The record's directory is now a file: writing the record fails.
        std::fs::write(&sub, "").unwrap();
        let e = s.seal(BulkTarget::Plan, node(), 3, b"plan").unwrap_err();
        assert!(
            matches!(e, SealFailure::Counter(CounterError::Record { .. })),
            "{e}"
        );
        assert_eq!(
            s.record.last(
                SigningKey::dev().public_key().key_id(),
                node(),
                BulkTarget::Plan
            ),
            None
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
