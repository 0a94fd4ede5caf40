//! What produced each artifact of a run, so that a resumed run reuses only
//! what the same settings made.
//!
//! Beside every artifact a stage writes (dataset, checkpoint, health report,
//! evaluated cell) lies `<artifact>.record.json`: the stage, the elast
//! version, the settings that shaped it (preset and config, sizes, seeds,
//! cases) and the ids of its inputs' records (the suite's by its bytes). A
//! record's id is a hash of all that, so a change anywhere upstream changes
//! every id below it. A stage whose artifact is there with a matching record
//! is reused; one without a record, or with a record that differs, is done
//! again, and the run says why. The record is written after its artifact: a
//! run killed between the two redoes the stage.
//!
//! A record also holds the hash of the bytes its stage made (`made`).
//! Two ids come from it. [`id_of`] names an artifact by how it was made
//! (settings and inputs, not bytes): the cells of a pair stay when its
//! checkpoint is rebuilt after being deleted (a checkout without it), though
//! training on several threads does not give the same bytes twice (README,
//! "Table 1's grid"). [`content_id_of`] names it by its bytes too: the model
//! health report uses it, so that a rebuilt checkpoint gets its own report
//! instead of the one its predecessor's bytes gave.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Result;
use crate::io::{read_json, write_json};

/// What produced an artifact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub stage: String,
    pub elast_version: String,
    /// The stage's own settings.
    pub settings: serde_json::Value,
    /// Input name -> the id of its record (or of its bytes).
    pub inputs: BTreeMap<String, String>,
    /// The hash of the artifact's bytes when its stage made it (none for a
    /// folder, and in records written before this field existed, whose ids
    /// stay as they were). Not compared when deciding reuse: a stage does
    /// not know its bytes before it runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub made: Option<String>,
}

impl Record {
    pub fn new(stage: &str, settings: serde_json::Value) -> Record {
        Record {
            stage: stage.to_string(),
            elast_version: elast_sim::VERSION.to_string(),
            settings,
            inputs: BTreeMap::new(),
            made: None,
        }
    }

    /// Adds an input by its id.
    pub fn input(mut self, name: &str, id: &str) -> Record {
        self.inputs.insert(name.to_string(), id.to_string());
        self
    }

    /// The record as a stage expects it, before it knows what it made.
    fn expected(&self) -> Record {
        Record {
            made: None,
            ..self.clone()
        }
    }

    /// The record's id: a hash of everything in it.
    pub fn id(&self) -> String {
        // serde_json writes maps in key order, so equal records give equal text.
        hash_bytes(serde_json::to_string(self).unwrap_or_default().as_bytes())
    }

    /// The first difference from `other`, for people.
    fn difference(&self, other: &Record) -> String {
        if self.stage != other.stage {
            return format!("stage {} != {}", other.stage, self.stage);
        }
        if self.elast_version != other.elast_version {
            return format!(
                "made by elast {}, this is {}",
                other.elast_version, self.elast_version
            );
        }
        if self.settings != other.settings {
            return format!("settings {} != {}", other.settings, self.settings);
        }
        for (name, id) in &self.inputs {
            match other.inputs.get(name) {
                Some(o) if o == id => {}
                Some(_) => return format!("its input {name} has changed"),
                None => return format!("it was made without input {name}"),
            }
        }
        "its inputs differ".into()
    }
}

/// The project's one content hash (`elast_sim::hash`).
pub use elast_sim::hash::hash_bytes;

/// What a record file's name adds to its artifact's.
const RECORD_SUFFIX: &str = ".record.json";

/// Where the record of `artifact` lives.
pub fn record_file(artifact: &Path) -> PathBuf {
    let mut name = artifact.as_os_str().to_owned();
    name.push(RECORD_SUFFIX);
    PathBuf::from(name)
}

/// Is `path` a record file (and not an artifact of its own)?
pub fn is_record_file(path: &Path) -> bool {
    path.to_string_lossy().ends_with(RECORD_SUFFIX)
}

/// How a stage's artifact stood when the run reached it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Status {
    /// Made now; there was none.
    Made,
    /// There, made with the same settings and inputs: reused.
    Reused,
    /// There, but not from these settings or inputs (the reason): made again.
    Redone(String),
}

impl Status {
    pub fn reused(&self) -> bool {
        *self == Status::Reused
    }
}

/// Whether `artifact` exists and was made as `expected` says.
pub fn check(artifact: &Path, expected: &Record) -> Status {
    if !artifact.exists() {
        return Status::Made;
    }
    check_record(artifact, expected)
}

/// Whether the record beside `artifact` says it was made as `expected`
/// says, whether or not the artifact itself is still there (a finished
/// run's dataset and models may be deleted; their records stay the inputs
/// of the cells made from them).
pub fn check_record(artifact: &Path, expected: &Record) -> Status {
    // Compared as written and read back, so that a number that JSON does
    // not round-trip bit for bit cannot make a record never match.
    let expected = serde_json::to_string(expected)
        .ok()
        .and_then(|t| serde_json::from_str::<Record>(&t).ok())
        .unwrap_or_else(|| expected.clone());
    match read_json::<Record>(&record_file(artifact)) {
        Ok(r) if r.expected() == expected.expected() => Status::Reused,
        Ok(r) => Status::Redone(expected.difference(&r)),
        Err(_) => Status::Redone("it has no readable record of what made it".into()),
    }
}

/// Runs a stage: reuses `artifact` if its record matches `expected`, else
/// `make`s it (which writes the artifact) and then writes the record.
pub fn ensure(
    artifact: &Path,
    expected: &Record,
    make: impl FnOnce() -> Result<()>,
) -> Result<Status> {
    let status = check(artifact, expected);
    if status.reused() {
        return Ok(status);
    }
    // The old record goes first: a run killed while `make` rewrites the
    // artifact must not leave the new artifact under the old record.
    let record = record_file(artifact);
    if record.exists() {
        std::fs::remove_file(&record).map_err(|e| elast_sim::SimError::io(&record, e))?;
    }
    make()?;
    let made = Record {
        made: content_hash(artifact)?,
        ..expected.clone()
    };
    write_json(&record_file(artifact), &made)?;
    Ok(status)
}

/// The hash of a file's bytes; `None` for a folder (or nothing there).
fn content_hash(artifact: &Path) -> Result<Option<String>> {
    if !artifact.is_file() {
        return Ok(None);
    }
    let bytes = std::fs::read(artifact).map_err(|e| elast_sim::SimError::io(artifact, e))?;
    Ok(Some(hash_bytes(&bytes)))
}

/// The id of an artifact's record without the hash of its bytes, as the
/// input of a later stage: how it was made (records written before `made`
/// existed have the same id as then).
pub fn id_of(artifact: &Path) -> Result<String> {
    Ok(read_json::<Record>(&record_file(artifact))?.expected().id())
}

/// The id of an artifact's record with the hash of its bytes: what was
/// made. A rebuilt artifact whose bytes differ gets a new one.
pub fn content_id_of(artifact: &Path) -> Result<String> {
    Ok(read_json::<Record>(&record_file(artifact))?.id())
}

/// The id of a small file by its bytes (a test suite).
pub fn file_id(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| elast_sim::SimError::io(path, e))?;
    Ok(hash_bytes(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_reused_only_when_they_match() {
        let dir = std::env::temp_dir().join(format!("elast-prov-{}", std::process::id()));
        let artifact = dir.join("a.txt");
        let quick = Record::new("collect", serde_json::json!({"quick": true}));
        let full = Record::new("collect", serde_json::json!({"quick": false}));
        let make = |text: &'static str| {
            let a = artifact.clone();
            move || crate::io::write_file(&a, text.as_bytes())
        };
        assert_eq!(ensure(&artifact, &quick, make("q")).unwrap(), Status::Made);
        assert_eq!(
            ensure(&artifact, &quick, make("x")).unwrap(),
            Status::Reused
        );
        assert_eq!(std::fs::read(&artifact).unwrap(), b"q");
        let Status::Redone(why) = ensure(&artifact, &full, make("f")).unwrap() else {
            panic!("a full run reused the quick artifact");
        };
        assert!(why.contains("settings"), "{why}");
        assert_eq!(std::fs::read(&artifact).unwrap(), b"f");
        // An artifact without a record is not trusted.
        std::fs::remove_file(record_file(&artifact)).unwrap();
        assert!(matches!(check(&artifact, &full), Status::Redone(_)));
        // Inputs are part of the identity.
        let a = full.clone().input("data", "1");
        let b = full.clone().input("data", "2");
        assert_ne!(a.id(), b.id());
        assert!(a.difference(&b).contains("data"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_rebuilt_artifact_keeps_its_settings_id_and_gets_a_new_content_id() {
        let dir = std::env::temp_dir().join(format!("elast-prov-made-{}", std::process::id()));
        let artifact = dir.join("model.bin");
        let train = Record::new("train", serde_json::json!({"seed": 0}));
        let write = |text: &'static str| {
            let a = artifact.clone();
            move || crate::io::write_file(&a, text.as_bytes())
        };
        assert_eq!(
            ensure(&artifact, &train, write("w1")).unwrap(),
            Status::Made
        );
        let (settings, first) = (id_of(&artifact).unwrap(), content_id_of(&artifact).unwrap());
        // The settings id is the one records had before `made` existed.
        assert_eq!(settings, train.id());
        assert_ne!(first, settings);
        // Reused: the record written with the bytes matches the expected one.
        assert_eq!(
            ensure(&artifact, &train, write("w2")).unwrap(),
            Status::Reused
        );
        assert_eq!(content_id_of(&artifact).unwrap(), first);
        // The same settings, rebuilt with other bytes (a nondeterministic
        // training): the same settings id, a new content id.
        std::fs::remove_file(&artifact).unwrap();
        assert_eq!(
            ensure(&artifact, &train, write("w2")).unwrap(),
            Status::Made
        );
        assert_eq!(id_of(&artifact).unwrap(), settings);
        let second = content_id_of(&artifact).unwrap();
        assert_ne!(second, first);
        // Rebuilt with the same bytes (a deterministic stage): the same ids.
        std::fs::remove_file(&artifact).unwrap();
        ensure(&artifact, &train, write("w2")).unwrap();
        assert_eq!(content_id_of(&artifact).unwrap(), second);
        // A record written before `made` existed: both ids are its old one.
        write_json(&record_file(&artifact), &train).unwrap();
        assert_eq!(content_id_of(&artifact).unwrap(), settings);
        assert_eq!(id_of(&artifact).unwrap(), settings);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
