//! Where a field path (`robots[1].dynamics.wheelbase`) stands in a world file's RON text,
//! so that a value the world's checks refuse is reported at its line and column like a
//! parse error. A small scanner of RON's structure (named-field structs, enum variants,
//! lists, maps, tuples, strings and comments): it needs no full parse, and a path it cannot
//! follow to the end (a field left at its default) gives the deepest part it found.

/// One step of a field path.
#[derive(Debug, PartialEq)]
enum Step<'a> {
    Key(&'a str),
    Index(usize),
}

/// `robots[1].dynamics.wheelbase` → `robots`, `[1]`, `dynamics`, `wheelbase`.
fn steps(path: &str) -> Vec<Step<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            out.push(Step::Key(key));
        }
        while let Some(r) = rest.strip_prefix('[') {
            let Some(end) = r.find(']') else { break };
            if let Ok(i) = r[..end].parse() {
                out.push(Step::Index(i));
            }
            rest = &r[end + 1..];
        }
    }
    out
}

/// The scanner over the text's bytes.
struct Scan<'a> {
    b: &'a [u8],
}

impl Scan<'_> {
    /// Past whitespace and comments.
    fn ws(&self, mut i: usize) -> usize {
        loop {
            while i < self.b.len() && self.b[i].is_ascii_whitespace() {
                i += 1;
            }
            if self.b[i..].starts_with(b"//") {
                while i < self.b.len() && self.b[i] != b'\n' {
                    i += 1;
                }
            } else if self.b[i..].starts_with(b"/*") {
                i += 2;
                while i < self.b.len() && !self.b[i..].starts_with(b"*/") {
                    i += 1;
                }
                i = (i + 2).min(self.b.len());
            } else {
                return i;
            }
        }
    }

    fn ident(&self, mut i: usize) -> usize {
        while i < self.b.len() && (self.b[i].is_ascii_alphanumeric() || self.b[i] == b'_') {
            i += 1;
        }
        i
    }

    /// Past a string literal starting at `i` (`"…"` with escapes).
    fn string(&self, mut i: usize) -> usize {
        i += 1;
        while i < self.b.len() {
            match self.b[i] {
                b'\\' => i += 2,
                b'"' => return i + 1,
                _ => i += 1,
            }
        }
        i
    }

    /// Past one value starting at `i` (a group, a string, a token, `Name(...)`).
    fn value(&self, i: usize) -> usize {
        let i = self.ws(i);
        match self.b.get(i) {
            Some(b'(' | b'[' | b'{') => self.group(i),
            Some(b'"') => self.string(i),
            Some(_) => {
                let mut j = i;
                while j < self.b.len() && !b",)]}:(".contains(&self.b[j]) {
                    if self.b[j] == b'"' {
                        break;
                    }
                    j += 1;
                }
                let k = self.ws(j);
                if self.b.get(k) == Some(&b'(') {
                    self.group(k)
                } else {
                    j.max(i + 1)
                }
            }
            None => i,
        }
    }

    /// Past a bracketed group starting at `i`.
    fn group(&self, i: usize) -> usize {
        let mut depth = 0usize;
        let mut j = i;
        while j < self.b.len() {
            match self.b[j] {
                b'"' => {
                    j = self.string(j);
                    continue;
                }
                b'/' if self.b[j..].starts_with(b"//") || self.b[j..].starts_with(b"/*") => {
                    j = self.ws(j);
                    continue;
                }
                b'(' | b'[' | b'{' => depth += 1,
                b')' | b']' | b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        return j + 1;
                    }
                }
                _ => {}
            }
            j += 1;
        }
        j
    }

    /// Inside the value at `i`: past a struct or variant name (and `Some(`) and the
    /// opening bracket; None for a value without one.
    fn enter(&self, i: usize) -> Option<usize> {
        let mut i = self.ws(i);
        loop {
            let j = self.ident(i);
            let k = self.ws(j);
            match self.b.get(k) {
                Some(b'(' | b'[' | b'{') => {
                    let inner = self.ws(k + 1);
                    // `Some((...))` and `Name((...))`: one more level
                    if j > i && matches!(self.b.get(inner), Some(b'(')) && &self.b[i..j] == b"Some"
                    {
                        i = inner;
                        continue;
                    }
                    return Some(k + 1);
                }
                _ => return None,
            }
        }
    }

    /// The value of field `key` inside a group (`i` just past its opening bracket).
    fn key(&self, mut i: usize, key: &str) -> Option<usize> {
        loop {
            i = self.ws(i);
            match self.b.get(i) {
                None | Some(b')' | b']' | b'}') => return None,
                Some(b',') => i += 1,
                _ => {
                    let j = self.ident(i);
                    let k = self.ws(j);
                    if j > i && self.b.get(k) == Some(&b':') {
                        if &self.b[i..j] == key.as_bytes() {
                            return Some(i);
                        }
                        i = self.value(k + 1);
                    } else {
                        i = self.value(i);
                    }
                }
            }
        }
    }

    /// The `n`-th element inside a list (`i` just past its opening bracket).
    fn index(&self, mut i: usize, n: usize) -> Option<usize> {
        let mut k = 0;
        loop {
            i = self.ws(i);
            match self.b.get(i) {
                None | Some(b')' | b']' | b'}') => return None,
                Some(b',') => i += 1,
                _ => {
                    if k == n {
                        return Some(i);
                    }
                    i = self.value(i);
                    k += 1;
                }
            }
        }
    }
}

/// 1-based line and column of the field at `path` in RON `text` (of the deepest part of the
/// path present), or None when not even its first part is there.
pub fn locate(text: &str, path: &str) -> Option<(usize, usize)> {
    let s = Scan { b: text.as_bytes() };
    let mut at: Option<usize> = None;
    let mut value = s.ws(0);
    for step in steps(path) {
        // a step naming the enum variant the value is (`costs[0].GoalDistance.last`)
        if let Step::Key(k) = step {
            let v = s.ws(value);
            let j = s.ident(v);
            if &s.b[v..j] == k.as_bytes() && s.b.get(s.ws(j)) == Some(&b'(') {
                continue;
            }
        }
        let inside = s.enter(value)?;
        let found = match step {
            Step::Key(k) => s.key(inside, k).map(|name| {
                // the value follows `name:`
                let colon = s.ws(s.ident(name));
                (name, s.ws(colon + 1))
            }),
            Step::Index(n) => s.index(inside, n).map(|e| (e, e)),
        };
        match found {
            Some((mark, v)) => {
                at = Some(mark);
                value = v;
            }
            None => break,
        }
    }
    let i = at?;
    let before = &text[..i];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    Some((line, col))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "// a world\nWorld(\n  name: \"a, (b)\",\n  dt: 0.25, /* c: 1 */\n  robots: [\n    Robot(name: \"r0\", dynamics: Bicycle(wheelbase: 3.0)),\n    (\n      name: \"r1\",\n      dynamics: Bicycle(\n        wheelbase: inf,\n      ),\n      costs: [Speed(weight: 1.0)],\n      goal: Some([1.0, 2.0]),\n    ),\n  ],\n)\n";

    #[test]
    fn paths_are_found_at_their_line_and_column() {
        assert_eq!(locate(TEXT, "dt"), Some((4, 3)));
        assert_eq!(locate(TEXT, "robots"), Some((5, 3)));
        assert_eq!(locate(TEXT, "robots[0]"), Some((6, 5)));
        assert_eq!(locate(TEXT, "robots[0].dynamics.wheelbase"), Some((6, 41)));
        assert_eq!(locate(TEXT, "robots[1].name"), Some((8, 7)));
        assert_eq!(locate(TEXT, "robots[1].dynamics.wheelbase"), Some((10, 9)));
        assert_eq!(locate(TEXT, "robots[1].costs[0].weight"), Some((12, 21)));
        // the variant's name in the path is the value itself
        assert_eq!(
            locate(TEXT, "robots[1].costs[0].Speed.weight"),
            Some((12, 21))
        );
        assert_eq!(locate(TEXT, "robots[1].goal"), Some((13, 7)));
    }

    #[test]
    fn a_path_missing_from_the_text_gives_its_deepest_part() {
        // `samples` is not written (its default applies): the robot itself
        assert_eq!(locate(TEXT, "robots[1].samples"), Some((7, 5)));
        assert_eq!(locate(TEXT, "robots[5]"), Some((5, 3)));
        assert_eq!(locate(TEXT, "horizon"), None);
        assert_eq!(locate("", "dt"), None);
    }

    #[test]
    fn steps_split_keys_and_indexes() {
        assert_eq!(
            steps("robots[1].costs[0].weight"),
            [
                Step::Key("robots"),
                Step::Index(1),
                Step::Key("costs"),
                Step::Index(0),
                Step::Key("weight")
            ]
        );
    }
}
