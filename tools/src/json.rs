//! Every JSON file the CLI writes goes through serde_json: strings escaped as JSON requires, and a
//! non-finite number written `null` (JSON has no NaN), so each file parses with a strict parser.

use anyhow::{Context as _, Result};
use std::path::Path;

/// Writes `value` as pretty JSON with a final newline.
pub fn write(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .with_context(|| format!("serialising {}", path.display()))?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}
