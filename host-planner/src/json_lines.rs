//! The JSON-lines loop of the scriptable commands (`forces`, `kin`): one query per
//! input line, one JSON answer line per query. Blank lines are skipped; a line that
//! cannot be answered (not UTF-8, not the expected JSON) gets
//! `{"error":"line N: ..."}` naming the line, and the stream goes on.

use std::io::{self, BufRead, Write};

use serde_json::{Map, Value, json};

/// Answer every non-blank line of `input` with `answer` on `output`, flushing after
/// each line (a caller piping queries sees each answer at once). Only I/O errors of the
/// streams end it early.
pub fn serve(
    input: impl BufRead,
    mut output: impl Write,
    mut answer: impl FnMut(&str) -> Result<Value, String>,
) -> io::Result<()> {
    for (idx, raw) in input.split(b'\n').enumerate() {
        let raw = raw?;
        let line = std::str::from_utf8(&raw).map_err(|e| format!("invalid UTF-8: {e}"));
        if line.as_ref().is_ok_and(|l| l.trim().is_empty()) {
            continue;
        }
        let out = line
            .and_then(&mut answer)
            .unwrap_or_else(|msg| json!({ "error": format!("line {}: {msg}", idx + 1) }));
        serde_json::to_writer(&mut output, &out)?;
        output.write_all(b"\n")?;
        output.flush()?;
    }
    Ok(())
}

/// `line` as a JSON object.
pub fn object(line: &str) -> Result<Map<String, Value>, String> {
    match serde_json::from_str::<Value>(line).map_err(|e| format!("invalid JSON: {e}"))? {
        Value::Object(obj) => Ok(obj),
        _ => Err("expected a JSON object".to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_answered_in_order_with_errors_naming_the_line() {
        let mut input = b"1\n\n  \r\n2\n".to_vec();
        input.extend_from_slice(&[0xff, b'\n']);
        input.extend_from_slice(b"x");
        let mut out = Vec::new();
        serve(&input[..], &mut out, |l| {
            l.trim()
                .parse::<i64>()
                .map(|n| json!(n * 10))
                .map_err(|e| e.to_string())
        })
        .unwrap();
        let lines: Vec<&str> = std::str::from_utf8(&out).unwrap().lines().collect();
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[..2], ["10", "20"]);
        assert!(
            lines[2].starts_with(r#"{"error":"line 5: invalid UTF-8"#),
            "{}",
            lines[2]
        );
        assert!(
            lines[3].starts_with(r#"{"error":"line 6: invalid digit"#),
            "{}",
            lines[3]
        );
    }
}
