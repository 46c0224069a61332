//! Pretty JSON that keeps numeric arrays on one line.
//!
//! `serde_json`'s pretty printer puts every array element on a line of its own, which makes
//! trajectories (thousands of short `[x, y, θ, z]` rows) long and hard to read. [`pretty`]
//! re-indents compact JSON text the same way except that an array holding only scalars, or
//! only arrays of scalars, stays on one line. Numbers and strings are copied verbatim, so
//! `f32` values keep their shortest round-trip spelling.

/// Re-indent valid compact JSON `text` (two spaces per level).
pub fn pretty(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len() + text.len() / 4);
    let mut depth = 0usize;
    let mut i = 0;
    let newline = |out: &mut String, depth: usize| {
        out.push('\n');
        for _ in 0..depth {
            out.push_str("  ");
        }
    };
    while i < b.len() {
        let c = b[i];
        match c {
            b'"' => {
                let end = string_end(b, i);
                out.push_str(&text[i..end]);
                i = end;
                continue;
            }
            b'[' if inline_array(b, i).is_some() => {
                let end = inline_array(b, i).unwrap_or(i + 1);
                out.push_str(&text[i..end]);
                i = end;
                continue;
            }
            b'{' | b'[' => {
                let close = if c == b'{' { b'}' } else { b']' };
                if b.get(i + 1) == Some(&close) {
                    out.push(c as char);
                    out.push(close as char);
                    i += 2;
                    continue;
                }
                out.push(c as char);
                depth += 1;
                newline(&mut out, depth);
            }
            b'}' | b']' => {
                depth = depth.saturating_sub(1);
                newline(&mut out, depth);
                out.push(c as char);
            }
            b',' => {
                out.push(',');
                newline(&mut out, depth);
            }
            b':' => out.push_str(": "),
            _ => out.push(c as char),
        }
        i += 1;
    }
    out
}

/// Index just past the string starting at `start` (a `"`).
fn string_end(b: &[u8], start: usize) -> usize {
    let mut i = start + 1;
    while i < b.len() {
        match b[i] {
            b'\\' => i += 2,
            b'"' => return i + 1,
            _ => i += 1,
        }
    }
    b.len()
}

/// If the array at `start` holds only scalars or arrays of scalars, the index past it.
fn inline_array(b: &[u8], start: usize) -> Option<usize> {
    let mut depth = 0usize;
    let mut i = start;
    while i < b.len() {
        match b[i] {
            b'"' => {
                i = string_end(b, i);
                continue;
            }
            b'{' => return None,
            b'[' => {
                depth += 1;
                if depth > 2 {
                    return None;
                }
            }
            b']' => {
                depth -= 1;
                if depth == 0 {
                    return Some(i + 1);
                }
            }
            _ => {}
        }
        i += 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numeric_rows_stay_on_one_line_and_objects_indent() {
        let v = serde_json::json!({"a": [1, 2.5, -3], "b": {"c": [[1, 2], [3, 4]], "d": "x]{,"},
                                   "e": [], "f": {}, "g": [{"h": 1}]});
        let text = pretty(&serde_json::to_string(&v).unwrap());
        let back: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, v);
        assert!(text.contains("\"a\": [1,2.5,-3]"), "{text}");
        assert!(text.contains("\"c\": [[1,2],[3,4]]"), "{text}");
        assert!(
            text.contains("\"e\": []") && text.contains("\"f\": {}"),
            "{text}"
        );
        assert!(text.contains("\"g\": [\n    {\n      \"h\": 1"), "{text}");
    }

    #[test]
    fn f32_values_keep_their_short_spelling() {
        let compact = serde_json::to_string(&[0.1f32, 1.5e-5, 12.345]).unwrap();
        assert_eq!(pretty(&compact), compact);
        assert!(compact.starts_with("[0.1,"), "{compact}");
    }
}
