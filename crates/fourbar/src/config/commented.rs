//! `fourbar config`: the configuration as TOML with a comment on every field. The values come
//! from serialising the configuration, the comments from the doc comments of the types (their
//! JSON schema, derived by `schemars`), and `toml_edit` places each comment in front of its key
//! or table header.

use schemars::generate::SchemaSettings;
use serde_json::Value as Json;
use toml_edit::{DocumentMut, Table};

use super::Config;

/// The opening lines of the printed file.
const HEADER: &str = "# fourbar experiment configuration. Every field is optional: an absent field takes the\n\
                      # value shown here (the thesis scenario). Units are SI; names carry them.\n";

/// Comment lines are wrapped to this many characters (with the leading `# `).
const WIDTH: usize = 95;

/// The JSON schema of [`Config`], every sub-schema inlined so that a walk by key finds each
/// field's description, default and allowed values in place.
#[must_use]
pub fn config_schema() -> Json {
    SchemaSettings::draft2020_12()
        .with(|s| s.inline_subschemas = true)
        .into_generator()
        .into_root_schema_for::<Config>()
        .to_value()
}

/// Writes `cfg` as TOML with a comment from the types' docs before every field and section;
/// optional fields that are absent are printed commented out with their schema example.
pub(super) fn commented_toml(cfg: &Config) -> String {
    let text = toml::to_string(cfg).unwrap_or_default();
    let Ok(mut doc) = text.parse::<DocumentMut>() else {
        return format!("{HEADER}\n{text}");
    };
    let schema = config_schema();
    let mut pending = String::new();
    decorate(doc.as_table_mut(), &schema, &mut pending);
    doc.set_trailing(pending);
    format!("{HEADER}{doc}")
}

/// Comments the entries of `table`, described by `schema`. Text that belongs before the next
/// entry of the document (the absent optional fields) is left in `pending`.
fn decorate(table: &mut Table, schema: &Json, pending: &mut String) {
    let names: Vec<(String, bool)> = table
        .iter()
        .map(|(k, item)| (k.to_owned(), item.is_table()))
        .collect();
    for (name, _) in names.iter().filter(|(_, is_table)| !is_table) {
        let (field, fallback) = field_schema(schema, name);
        let text = std::mem::take(pending) + &comment(&doc_text(field, fallback));
        if let Some(mut key) = table.key_mut(name) {
            key.leaf_decor_mut().set_prefix(text);
        }
    }
    for (name, field) in properties(schema) {
        if table.contains_key(name) {
            continue;
        }
        let example = field
            .get("examples")
            .and_then(Json::as_array)
            .and_then(|e| e.first())
            .and_then(toml_value);
        pending.push_str(&comment(&doc_text(Some(field), None)));
        pending.push_str(&match example {
            Some(v) => format!("# {name} = {v}\n"),
            None => format!("# {name} = (no example)\n"),
        });
    }
    for (name, _) in names.iter().filter(|(_, is_table)| *is_table) {
        let (field, fallback) = field_schema(schema, name);
        let Some(sub) = table.get_mut(name).and_then(|i| i.as_table_mut()) else {
            continue;
        };
        sub.set_implicit(false);
        let text = std::mem::take(pending) + "\n" + &comment(&doc_text(field, fallback));
        sub.decor_mut().set_prefix(text);
        decorate(sub, field.unwrap_or(&Json::Null), pending);
    }
}

/// The alternatives of an enum's schema (`oneOf`, `anyOf`), empty for other schemas.
fn alternatives(schema: &Json) -> impl Iterator<Item = &Json> {
    ["oneOf", "anyOf"]
        .into_iter()
        .filter_map(|k| schema.get(k).and_then(Json::as_array))
        .flatten()
}

/// The named properties of an object schema, in field order.
fn properties(schema: &Json) -> impl Iterator<Item = (&String, &Json)> {
    schema
        .get("properties")
        .and_then(Json::as_object)
        .into_iter()
        .flatten()
}

/// The schema of the key `name` in `schema`, looked up in its properties or in those of an
/// enum alternative (a variant with data); with the variant's own schema, which holds the
/// variant's doc.
fn field_schema<'a>(schema: &'a Json, name: &str) -> (Option<&'a Json>, Option<&'a Json>) {
    if let Some(field) = schema.get("properties").and_then(|p| p.get(name)) {
        return (Some(field), None);
    }
    for alt in alternatives(schema) {
        if let Some(field) = alt.get("properties").and_then(|p| p.get(name)) {
            return (Some(field), Some(alt));
        }
    }
    (None, None)
}

/// The comment of a field: its doc (or its enum variant's), then the values it takes when it
/// is an enum.
fn doc_text(field: Option<&Json>, variant: Option<&Json>) -> String {
    let description = [field, variant]
        .into_iter()
        .flatten()
        .find_map(|s| s.get("description").and_then(Json::as_str));
    let mut text = plain(description.unwrap_or("(undocumented)"));
    if let Some(values) = field.map(enum_values).filter(|v| !v.is_empty()) {
        text.push_str("\nOne of ");
        text.push_str(&values.join(", "));
        text.push('.');
    }
    text
}

/// The values an enum's schema admits, spelled as in the file: `"name"` for a unit variant,
/// `{ name = { field, ... } }` for a variant with data.
fn enum_values(schema: &Json) -> Vec<String> {
    let quoted = |v: &Json| v.as_str().map(|s| format!("\"{s}\""));
    let mut values: Vec<String> = schema
        .get("enum")
        .and_then(Json::as_array)
        .into_iter()
        .flatten()
        .filter_map(quoted)
        .collect();
    for alt in alternatives(schema) {
        if let Some(v) = alt.get("const").and_then(quoted) {
            values.push(v);
        } else if let Some(enumerated) = alt.get("enum").and_then(Json::as_array) {
            values.extend(enumerated.iter().filter_map(quoted));
        } else if let Some((variant, data)) = properties(alt).next() {
            let fields: Vec<&str> = properties(data).map(|(k, _)| k.as_str()).collect();
            values.push(format!("{{ {variant} = {{ {} }} }}", fields.join(", ")));
        }
    }
    values
}

/// A schema example as a TOML value (`None` for null and for what TOML cannot hold).
fn toml_value(v: &Json) -> Option<toml_edit::Value> {
    Some(match v {
        Json::Bool(b) => (*b).into(),
        Json::Number(n) => match n.as_i64() {
            Some(i) => i.into(),
            None => n.as_f64()?.into(),
        },
        Json::String(s) => s.as_str().into(),
        // A table-valued field's example, as an inline table.
        Json::Object(map) => {
            let mut t = toml_edit::InlineTable::new();
            for (k, v) in map {
                t.insert(k, toml_value(v)?);
            }
            t.into()
        }
        _ => return None,
    })
}

/// Rustdoc text as plain prose: intra-doc links (``[`Name`]``) and links (`[text](target)`)
/// reduced to their text, each paragraph on one line. Other brackets stay.
fn plain(doc: &str) -> String {
    let mut out = String::with_capacity(doc.len());
    let mut rest = doc;
    while let Some(open) = rest.find('[') {
        out.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        let close = after.find(']');
        let link = close.and_then(|close| {
            let text = &after[..close];
            let tail = &after[close + 1..];
            match tail
                .strip_prefix('(')
                .and_then(|t| t.find(')').map(|e| &t[e + 1..]))
            {
                Some(past_target) => Some((text, past_target)),
                None => text.starts_with('`').then_some((text, tail)),
            }
        });
        match link {
            Some((text, past)) => {
                out.push_str(text);
                rest = past;
            }
            None => {
                out.push('[');
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out.split("\n\n")
        .map(|p| p.split_whitespace().collect::<Vec<_>>().join(" "))
        .collect::<Vec<_>>()
        .join("\n")
}

/// `text` as `# ` comment lines of at most [`WIDTH`] columns, broken at spaces only (longer
/// words stay whole).
fn comment(text: &str) -> String {
    let options = textwrap::Options::new(WIDTH)
        .initial_indent("# ")
        .subsequent_indent("# ")
        .word_separator(textwrap::WordSeparator::AsciiSpace)
        .word_splitter(textwrap::WordSplitter::NoHyphenation)
        .break_words(false);
    let mut out = String::new();
    for paragraph in text.lines() {
        for line in textwrap::wrap(paragraph, &options) {
            out.push_str(line.trim_end());
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn rustdoc_links_become_text_and_lines_wrap() {
        assert_eq!(
            plain("See [`Edge`] and [the docs](https://x.invalid/a).\nNext [0, 1) line.\n\nTwo."),
            "See `Edge` and the docs. Next [0, 1) line.\nTwo."
        );
        let c = comment(&"word ".repeat(40));
        assert!(c.lines().all(|l| l.chars().count() <= WIDTH), "{c}");
        assert!(c.lines().all(|l| l.starts_with("# word")), "{c}");
        assert_eq!(c.lines().count(), 3, "{c}");
    }

    #[test]
    fn enum_values_are_spelled_as_in_the_file() {
        let schema = config_schema();
        let q = &schema["properties"]["ilc"]["properties"]["q_filter"];
        assert_eq!(
            enum_values(q),
            [
                "\"none\"",
                "{ butterworth = { cutoff_hz, order } }",
                "{ gaussian = { cutoff_hz } }"
            ]
        );
        let law = &schema["properties"]["controller"]["properties"]["law"];
        assert_eq!(enum_values(law), ["\"pid\"", "\"pd\""]);
    }
}
