//! [`Warnings`]: the problems that did not stop loading, deduplicated and capped as they are collected.
//!
//! A warning is made per statement that has a problem, so a file written to provoke them (8 MiB of
//! `mtllib / / / ...` is four million unusable library names) could otherwise make millions: they would fill
//! the loader's memory, then every copy of the scene (a coordinator's reply to the client, the blob each worker
//! downloads). So the same text is kept once with a count, at most [`Warnings::MAX_DISTINCT`] texts are kept,
//! each cut to [`Warnings::MAX_TEXT_BYTES`], and what is beyond the cap is only counted. A scene's warnings are
//! therefore a few tens of kilobytes at most, whatever its files hold.

use std::collections::HashMap;

/// Warnings collected while loading, in order of first appearance.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Warnings {
    /// Each distinct text kept and how many times it was given, in order of first appearance.
    distinct: Vec<(String, usize)>,
    /// Where each text of `distinct` is, so a repeat is counted without a search.
    index: HashMap<String, usize>,
    /// How many warnings were given once `distinct` was full and were not one of its texts: counted only.
    beyond: usize,
}

impl Warnings {
    /// The most distinct texts kept: far more than a real scene has (the project's scenes have at most a few),
    /// and 64 texts of at most [`Warnings::MAX_TEXT_BYTES`] are 32 KiB, which fits any reply.
    pub const MAX_DISTINCT: usize = 64;
    /// The longest text kept, in bytes: room for two file names and a material name; a longer one (a `usemtl`
    /// name can be a whole line of megabytes) is cut, with `...` at the end.
    pub const MAX_TEXT_BYTES: usize = 512;

    /// No warnings yet.
    pub fn new() -> Warnings {
        Warnings::default()
    }

    /// Adds one warning: counted against its text if that is kept already, kept if there is room, else counted
    /// as beyond the cap.
    pub fn push(&mut self, text: String) {
        self.add(text, 1);
    }

    /// Adds `count` warnings of one text.
    fn add(&mut self, text: String, count: usize) {
        let text = shortened(text);
        if let Some(&position) = self.index.get(&text) {
            if let Some((_, seen)) = self.distinct.get_mut(position) {
                *seen = seen.saturating_add(count);
            }
        } else if self.distinct.len() < Self::MAX_DISTINCT {
            self.index.insert(text.clone(), self.distinct.len());
            self.distinct.push((text, count));
        } else {
            self.beyond = self.beyond.saturating_add(count);
        }
    }

    /// Adds every warning of `other`, with their counts.
    pub fn append(&mut self, other: &Warnings) {
        for (text, count) in &other.distinct {
            self.add(text.clone(), *count);
        }
        self.beyond = self.beyond.saturating_add(other.beyond);
    }

    /// One line per kept text, `(N times)` after one given more than once, and `and N more warnings` last if
    /// some were beyond the cap.
    pub fn into_lines(self) -> Vec<String> {
        let mut lines: Vec<String> = self
            .distinct
            .into_iter()
            .map(|(text, count)| if count > 1 { format!("{text} ({count} times)") } else { text })
            .collect();
        if self.beyond > 0 {
            lines.push(format!(
                "and {} more warning{} not shown (only the first {} different ones are kept)",
                self.beyond,
                if self.beyond == 1 { "" } else { "s" },
                Self::MAX_DISTINCT
            ));
        }
        lines
    }
}

impl Extend<String> for Warnings {
    fn extend<I: IntoIterator<Item = String>>(&mut self, texts: I) {
        for text in texts {
            self.push(text);
        }
    }
}

/// `text` cut to at most [`Warnings::MAX_TEXT_BYTES`] on a character boundary, `...` marking the cut.
fn shortened(mut text: String) -> String {
    if text.len() <= Warnings::MAX_TEXT_BYTES {
        return text;
    }
    let mut end = Warnings::MAX_TEXT_BYTES - 3;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    text.truncate(end);
    text.push_str("...");
    text
}

#[cfg(test)]
mod tests {
    use super::Warnings;

    #[test]
    fn repeats_are_counted_and_the_rest_capped() {
        let mut warnings = Warnings::new();
        for _ in 0..1000 {
            warnings.push("a.obj: bad".to_owned());
        }
        for index in 0..Warnings::MAX_DISTINCT + 10 {
            warnings.push(format!("b.obj: line {index}"));
        }
        let lines = warnings.into_lines();
        assert_eq!(lines.len(), Warnings::MAX_DISTINCT + 1);
        assert_eq!(lines[0], "a.obj: bad (1000 times)");
        assert_eq!(lines[1], "b.obj: line 0");
        assert_eq!(
            lines.last().map(String::as_str),
            Some("and 11 more warnings not shown (only the first 64 different ones are kept)")
        );
    }

    #[test]
    fn long_texts_are_cut_on_a_character_boundary() {
        let mut warnings = Warnings::new();
        warnings.push("é".repeat(10_000));
        let lines = warnings.into_lines();
        assert!(lines[0].len() <= Warnings::MAX_TEXT_BYTES && lines[0].ends_with("..."), "{}", lines[0].len());
    }

    #[test]
    fn appending_keeps_the_counts() {
        let mut first = Warnings::new();
        first.push("x".to_owned());
        let mut second = Warnings::new();
        second.push("x".to_owned());
        second.push("y".to_owned());
        first.append(&second);
        assert_eq!(first.into_lines(), ["x (2 times)", "y"]);
    }
}
