//! Where a field is in a configuration file: the dotted name at an error's byte offset, the line
//! and column of a dotted name, from `toml_edit`'s spans of the parsed document.

use toml_edit::TableLike;

use crate::error::{ConfigError, Error};

/// A TOML parse or type error as one line: the file, line and column, the dotted key and
/// toml's reason (without its multi-line caret diagram).
#[must_use]
pub fn toml_error(text: &str, origin: &str, e: &toml::de::Error) -> Error {
    let (field, line_col) = match e.span() {
        Some(span) => (
            field_at(text, span.start).unwrap_or_default(),
            Some(line_col(text, span.start)),
        ),
        None => (String::new(), None),
    };
    Error::Config(ConfigError {
        origin: origin.to_owned(),
        field,
        line_col,
        reason: e.message().trim().replace('\n', " "),
    })
}

/// 1-based line and column (in bytes) of a byte offset.
pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |p| before.len() - p - 1)
        + 1;
    (line, col)
}

/// The dotted name of the key, value or table header at a byte offset of a TOML document
/// (`None` when the text does not parse or nothing is there).
pub(super) fn field_at(text: &str, offset: usize) -> Option<String> {
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut path = Vec::new();
    find_offset(doc.as_table(), offset, &mut path).then(|| path.join("."))
}

/// Descends into the entry of `table` whose key, header or value holds `offset`, pushing its
/// key onto `path`; false when no entry does.
fn find_offset(table: &dyn TableLike, offset: usize, path: &mut Vec<String>) -> bool {
    let contains = |span: Option<std::ops::Range<usize>>| span.is_some_and(|s| s.contains(&offset));
    for (name, _) in table.iter() {
        let Some((key, item)) = table.get_key_value(name) else {
            continue;
        };
        path.push(name.to_owned());
        // A sub-table's entries may lie anywhere after its header, so descend before judging.
        if let Some(sub) = item.as_table_like()
            && find_offset(sub, offset, path)
        {
            return true;
        }
        if contains(key.span()) || contains(item.span()) {
            return true;
        }
        path.pop();
    }
    false
}

/// Line and column of a dotted key `a.b.c` in a document (`None` when the text does not parse
/// or the key is not written in it).
pub(super) fn locate_key(text: &str, dotted: &str) -> Option<(usize, usize)> {
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut table: &dyn TableLike = doc.as_table();
    let mut span = None;
    for name in dotted.split('.') {
        let (key, item) = table.get_key_value(name)?;
        span = key.span();
        match item.as_table_like() {
            Some(sub) => table = sub,
            None => break,
        }
    }
    Some(line_col(text, span?.start))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn field_at_finds_section_and_key() {
        let text = "[a]\nx = 1\n[b.c]\n  y = 2\n";
        let off = text.find('y').unwrap();
        assert_eq!(field_at(text, off).as_deref(), Some("b.c.y"));
        assert_eq!(line_col(text, off), (4, 3));
        assert_eq!(
            field_at(text, text.find('2').unwrap()).as_deref(),
            Some("b.c.y")
        );
        assert_eq!(
            field_at(text, text.find('c').unwrap()).as_deref(),
            Some("b.c")
        );
        assert_eq!(locate_key(text, "b.c.y"), Some((4, 3)));
        assert_eq!(locate_key(text, "a.x"), Some((2, 1)));
        assert_eq!(locate_key(text, "a.z"), None);
    }

    #[test]
    fn inline_tables_and_dotted_keys_are_found() {
        let text = "[ilc]\nq_filter = { gaussian = { cutoff_hz = 5.0 } }\nwatchdog.floor = 1\n";
        let off = text.find("5.0").unwrap();
        assert_eq!(
            field_at(text, off).as_deref(),
            Some("ilc.q_filter.gaussian.cutoff_hz")
        );
        assert_eq!(locate_key(text, "ilc.watchdog.floor"), Some((3, 10)));
    }
}
