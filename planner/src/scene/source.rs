//! Where a scene error is: file, line and column of a byte offset of the text, and the
//! dotted field path of the key there. The messages are an output format (the command
//! line prints them): every check states its field and span.

use std::ops::Range;

/// A scene error with its location: `FILE:LINE:COLUMN: FIELD: MESSAGE`, or
/// `FILE: MESSAGE` for the file as a whole (it cannot be read).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", self.located())]
pub struct SceneError {
    /// File name as given to [`super::Scene::parse`].
    pub file: String,
    /// 1-based line; 0 for the file as a whole.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// Dotted field path (e.g. `grasp.contacts[1].point_m`).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl SceneError {
    fn located(&self) -> String {
        if self.line == 0 {
            format!("{}: {}", self.file, self.message)
        } else {
            format!(
                "{}:{}:{}: {}: {}",
                self.file, self.line, self.column, self.field, self.message
            )
        }
    }
}

/// A scene text with its file name: turns byte offsets into [`SceneError`] locations.
pub struct Src<'a> {
    /// File name for the messages.
    pub file: &'a str,
    /// The TOML text.
    pub text: &'a str,
}

impl Src<'_> {
    /// The error `message` about `field` at the start of `span` (the file start without a
    /// span); an empty `field` is the dotted key at that offset.
    pub fn err(
        &self,
        span: Option<Range<usize>>,
        field: &str,
        message: impl Into<String>,
    ) -> SceneError {
        let off = span.map(|r| r.start).unwrap_or(0).min(self.text.len());
        let before = &self.text[..off];
        let line = before.matches('\n').count() + 1;
        let column = off - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1;
        let field = if field.is_empty() {
            self.field_at(off)
        } else {
            field.to_string()
        };
        SceneError {
            file: self.file.to_string(),
            line,
            column,
            field,
            message: message.into(),
        }
    }

    /// The text deserialized; a TOML error is located at the key it is about (errors
    /// inside tagged tables, the shapes, carry the table's span: the key is searched
    /// from there) and unknown keys with a unit suffix the format does not use get a
    /// hint.
    pub fn deserialize<T: serde::de::DeserializeOwned>(&self) -> Result<T, SceneError> {
        toml::from_str(self.text).map_err(|e| {
            let msg = e.message().trim().to_string();
            let mut span = e.span();
            if let (Some(key), Some(sp)) = (
                msg.strip_prefix("unknown field `")
                    .and_then(|k| k.split('`').next()),
                &span,
            ) && let Some(off) = self.find_key(sp.start, key)
            {
                span = Some(off..off + key.len());
            }
            let msg = unit_hint(&msg)
                .map(|h| format!("{msg} ({h})"))
                .unwrap_or(msg);
            self.err(span, "", msg)
        })
    }

    /// Offset of the first line at or after `from` whose key is `key`.
    pub fn find_key(&self, from: usize, key: &str) -> Option<usize> {
        let mut off = self.text[..from.min(self.text.len())]
            .rfind('\n')
            .map(|i| i + 1)
            .unwrap_or(0);
        for line in self.text[off..].split_inclusive('\n') {
            let t = line.trim_start();
            if let Some((k, _)) = t.split_once('=')
                && k.trim() == key
            {
                return Some(off + (line.len() - t.len()));
            }
            off += line.len();
        }
        None
    }

    /// Dotted key at a byte offset: the last table header above plus the key of the line.
    fn field_at(&self, off: usize) -> String {
        let start = self.text[..off].rfind('\n').map(|i| i + 1).unwrap_or(0);
        let end = self.text[off..]
            .find('\n')
            .map(|i| off + i)
            .unwrap_or(self.text.len());
        let line = &self.text[start..end];
        let key = line
            .split_once('=')
            .map(|(k, _)| k.trim().to_string())
            .unwrap_or_default();
        let before = &self.text[..end];
        let header = before
            .lines()
            .rev()
            .find_map(|l| {
                let t = l.trim();
                t.starts_with('[').then(|| {
                    let name = t.trim_matches(|c| c == '[' || c == ']').to_string();
                    // An array of tables: the index of this entry.
                    if t.starts_with("[[") {
                        let index = before.lines().filter(|x| x.trim() == t).count() - 1;
                        format!("{name}[{index}]")
                    } else {
                        name
                    }
                })
            })
            .unwrap_or_default();
        match (header.is_empty(), key.is_empty()) {
            (true, _) => key,
            (false, true) => header,
            (false, false) => format!("{header}.{key}"),
        }
    }
}

/// A hint for keys with a unit suffix the format does not use.
fn unit_hint(msg: &str) -> Option<&'static str> {
    let key = msg.strip_prefix("unknown field `")?.split('`').next()?;
    for (suffix, hint) in [
        ("_mm", "lengths are in metres: use the `_m` key"),
        ("_cm", "lengths are in metres: use the `_m` key"),
        ("_rad", "angles are in degrees: use the `_deg` key"),
        ("_g", "masses are in kilograms: use the `_kg` key"),
    ] {
        if key.ends_with(suffix) {
            return Some(hint);
        }
    }
    if !key.contains('_') {
        return Some("every quantity carries its unit in the key name, e.g. `radius_m`");
    }
    None
}
