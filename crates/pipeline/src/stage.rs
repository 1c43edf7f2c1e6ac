//! Stage records: a long step (a training, an experiment) writes what it ran with, so a rerun
//! with the same inputs is skipped when it finished and resumed when it did not, and any
//! change of its inputs starts it anew.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::Result;

/// A step's record on disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// What the step ran with; any change reruns it.
    pub inputs: Value,
    /// Records written before this field were written at the end of their step.
    #[serde(default = "finished_by_default")]
    pub finished: bool,
    /// The step's summary numbers, once finished.
    #[serde(default)]
    pub numbers: Map<String, Value>,
}

/// Where a step stands against its record.
#[derive(Debug, Clone, PartialEq)]
pub enum StageState {
    /// No record with these inputs: start from nothing.
    Fresh,
    /// Started with these inputs and cut short: continue what it left.
    Unfinished,
    /// Finished with these inputs: its numbers.
    Done(Map<String, Value>),
}

/// A step's record file and its inputs now.
#[derive(Debug, Clone)]
pub struct Stage {
    path: PathBuf,
    inputs: Value,
}

impl Stage {
    /// The inputs are compared as JSON text would give them back (an f32 read back from text
    /// differs from a direct conversion).
    pub fn new(path: &Path, inputs: &impl Serialize) -> Self {
        let inputs = serde_json::to_string(inputs)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(Value::Null);
        Self {
            path: path.to_path_buf(),
            inputs,
        }
    }

    /// The inputs now, as they are compared with the record's.
    pub fn inputs(&self) -> &Value {
        &self.inputs
    }

    /// Where the step stands; `force` always starts it anew.
    pub fn state(&self, force: bool) -> StageState {
        let record = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| serde_json::from_str::<StageRecord>(&t).ok());
        match record {
            Some(r) if !force && r.inputs == self.inputs => {
                if r.finished {
                    StageState::Done(r.numbers)
                } else {
                    StageState::Unfinished
                }
            }
            _ => StageState::Fresh,
        }
    }

    /// Records that the step has begun (a cut-short run resumes from here).
    pub fn started(&self) -> Result<()> {
        self.write(false, Map::new())
    }

    /// Records that the step finished, with its numbers.
    pub fn finished(&self, numbers: Map<String, Value>) -> Result<()> {
        self.write(true, numbers)
    }

    fn write(&self, finished: bool, numbers: Map<String, Value>) -> Result<()> {
        let record = StageRecord {
            inputs: self.inputs.clone(),
            finished,
            numbers,
        };
        let text = serde_json::to_string_pretty(&record)
            .map_err(|e| crate::PipelineError::Invalid(e.to_string()))?;
        energymap_formats::io::write_text(&self.path, &(text + "\n"))?;
        Ok(())
    }
}

fn finished_by_default() -> bool {
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_stage_is_skipped_when_unchanged_resumed_when_cut_short_and_rerun_when_changed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stages").join("step.json");
        let stage = Stage::new(&path, &json!({ "steps": 100, "lr": 1e-3f32 }));
        assert_eq!(stage.state(false), StageState::Fresh, "no record yet");
        stage.started().unwrap();
        assert_eq!(stage.state(false), StageState::Unfinished);
        let mut numbers = Map::new();
        numbers.insert("mare".into(), json!(0.05));
        stage.finished(numbers.clone()).unwrap();
        // The same inputs, built again (the f32 survives the round trip through text).
        let again = Stage::new(&path, &json!({ "steps": 100, "lr": 1e-3f32 }));
        assert_eq!(again.state(false), StageState::Done(numbers));
        assert_eq!(again.state(true), StageState::Fresh, "--force reruns");
        let changed = Stage::new(&path, &json!({ "steps": 200, "lr": 1e-3f32 }));
        assert_eq!(changed.state(false), StageState::Fresh);
    }

    #[test]
    fn a_record_without_the_finished_field_counts_as_finished() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("old.json");
        std::fs::write(&path, r#"{"inputs": {"a": 1}, "numbers": {"x": 2}}"#).unwrap();
        let stage = Stage::new(&path, &json!({ "a": 1 }));
        let StageState::Done(n) = stage.state(false) else {
            panic!("an old finished record is done");
        };
        assert_eq!(n["x"], json!(2));
        std::fs::write(&path, "{ not json").unwrap();
        assert_eq!(
            stage.state(false),
            StageState::Fresh,
            "a torn record reruns"
        );
    }
}
