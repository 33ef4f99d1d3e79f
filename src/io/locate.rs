//! Finds where things are in a RON source, for located validation errors. `ron` reports
//! positions for syntax errors only; after a successful parse we still want
//! `file:line:column` for "duplicate id" and the like, so this scans the text for a top-level
//! field and the start of each element of its list (skipping strings and comments).

/// 1-based line and column.
pub type Pos = (usize, usize);

struct Scanner<'a> {
    s: &'a [u8],
    i: usize,
    line: usize,
    col: usize,
}

impl<'a> Scanner<'a> {
    /// Past the character here: a whole string, or one character, keeping `depth` (the
    /// brackets open) up to date.
    fn step_over(&mut self, depth: &mut usize) {
        match self.s[self.i] {
            b'"' => return self.skip_string(),
            b'(' | b'[' | b'{' => *depth += 1,
            b')' | b']' | b'}' => *depth = depth.saturating_sub(1),
            _ => {}
        }
        self.bump();
    }

    fn bump(&mut self) {
        if self.s[self.i] == b'\n' {
            self.line += 1;
            self.col = 1;
        } else {
            self.col += 1;
        }
        self.i += 1;
    }

    /// Skips whitespace and comments.
    fn skip_trivia(&mut self) {
        while self.i < self.s.len() {
            let c = self.s[self.i];
            if c.is_ascii_whitespace() {
                self.bump();
            } else if self.s[self.i..].starts_with(b"//") {
                while self.i < self.s.len() && self.s[self.i] != b'\n' {
                    self.bump();
                }
            } else if self.s[self.i..].starts_with(b"/*") {
                while self.i < self.s.len() && !self.s[self.i..].starts_with(b"*/") {
                    self.bump();
                }
                for _ in 0..2 {
                    if self.i < self.s.len() {
                        self.bump();
                    }
                }
            } else {
                break;
            }
        }
    }

    fn skip_string(&mut self) {
        self.bump(); // opening quote
        while self.i < self.s.len() {
            let c = self.s[self.i];
            self.bump();
            if c == b'\\' && self.i < self.s.len() {
                self.bump();
            } else if c == b'"' {
                break;
            }
        }
    }
}

/// Start positions of the top-level `field` itself and of each element of its list value.
/// Returns `None` when the field is not found.
pub fn field_and_elements(src: &str, field: &str) -> Option<(Pos, Vec<Pos>)> {
    let mut sc = Scanner {
        s: src.as_bytes(),
        i: 0,
        line: 1,
        col: 1,
    };
    let mut depth = 0usize;
    while sc.i < sc.s.len() {
        sc.skip_trivia();
        if sc.i >= sc.s.len() {
            break;
        }
        let c = sc.s[sc.i];
        match c {
            c if c.is_ascii_alphabetic() || c == b'_' => {
                let start = (sc.line, sc.col);
                let from = sc.i;
                while sc.i < sc.s.len()
                    && (sc.s[sc.i].is_ascii_alphanumeric() || sc.s[sc.i] == b'_')
                {
                    sc.bump();
                }
                let ident = &src[from..sc.i];
                if depth == 1 && ident == field {
                    sc.skip_trivia();
                    if sc.i < sc.s.len() && sc.s[sc.i] == b':' {
                        sc.bump();
                        return Some((start, elements(&mut sc)));
                    }
                }
            }
            _ => sc.step_over(&mut depth),
        }
    }
    None
}

/// With the scanner just after `field:`, the start of each element when the value is a list.
fn elements(sc: &mut Scanner) -> Vec<Pos> {
    let mut out = Vec::new();
    sc.skip_trivia();
    if sc.i >= sc.s.len() || sc.s[sc.i] != b'[' {
        return out;
    }
    sc.bump();
    let mut depth = 0usize;
    let mut expecting = true;
    while sc.i < sc.s.len() {
        sc.skip_trivia();
        if sc.i >= sc.s.len() {
            break;
        }
        let c = sc.s[sc.i];
        if depth == 0 {
            match c {
                b']' => break,
                b',' => {
                    expecting = true;
                    sc.bump();
                    continue;
                }
                _ if expecting => {
                    out.push((sc.line, sc.col));
                    expecting = false;
                }
                _ => {}
            }
        }
        sc.step_over(&mut depth);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_fields_and_elements_past_comments_and_strings() {
        let src = "Level(\n  name: \"a ( [ tricky\",\n  // markers: [\n  markers: [\n    (id: 1), /* x */ (id: 2),\n    (id: 3, p: (1, [2])),\n  ],\n)";
        let (field, els) = field_and_elements(src, "markers").unwrap();
        assert_eq!(field, (4, 3));
        assert_eq!(els, vec![(5, 5), (5, 22), (6, 5)]);
        assert!(field_and_elements(src, "missing").is_none());
    }
}
