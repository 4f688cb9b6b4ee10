//! Resolving what a person says ("a chemist", "Traffic lights", "panetteria")
//! to ontology classes.

use semmap_core::semantics::ClassId;

/// Where a label came from; earlier kinds rank first when a label is shared.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelKind {
    /// `rdfs:label`.
    Label,
    /// `skos:prefLabel`.
    PrefLabel,
    /// The local name of the class IRI (after `#` or the last `/`).
    LocalName,
    /// `skos:altLabel` (synonyms).
    AltLabel,
    /// One alternative of a local name that joins them with "Or"
    /// (schema.org's `CafeOrCoffeeShop`: "Cafe", "Coffee Shop"), so the
    /// words people say name the class; ranked last, so a class labelled
    /// so itself comes first.
    LocalNamePart,
}

/// The words of a CamelCase or snake_case name: "CafeOrCoffeeShop" →
/// Cafe, Or, Coffee, Shop; "traffic_lights" → traffic, lights; a run of
/// capitals stays one word ("HTTPServer" → HTTP, Server).
pub fn words(name: &str) -> Vec<String> {
    let chars: Vec<char> = name.chars().collect();
    let mut out = Vec::new();
    let mut word = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if c == '_' || c == '-' || c.is_whitespace() {
            if !word.is_empty() {
                out.push(std::mem::take(&mut word));
            }
            continue;
        }
        let prev = i.checked_sub(1).map(|j| chars[j]);
        let next = chars.get(i + 1).copied();
        let boundary = c.is_uppercase()
            && !word.is_empty()
            && (prev.is_some_and(|p| p.is_lowercase() || p.is_ascii_digit())
                || next.is_some_and(char::is_lowercase) && prev.is_some_and(char::is_uppercase));
        if boundary {
            out.push(std::mem::take(&mut word));
        }
        word.push(c);
    }
    if !word.is_empty() {
        out.push(word);
    }
    out
}

/// The alternatives of a name that joins them with the word "or"
/// ("CafeOrCoffeeShop" → "Cafe", "Coffee Shop"); none when it has no "or"
/// between two words.
pub fn or_alternatives(name: &str) -> Vec<String> {
    // The word "or" is the letters o, r side by side: without them (most
    // names), no need to split into words.
    if !name.as_bytes().windows(2).any(|w| w.eq_ignore_ascii_case(b"or")) {
        return Vec::new();
    }
    let w = words(name);
    let parts: Vec<String> =
        w.split(|x| x.eq_ignore_ascii_case("or")).filter(|p| !p.is_empty()).map(|p| p.join(" ")).collect();
    if parts.len() < 2 { Vec::new() } else { parts }
}

/// One label of one class.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct LabelEntry {
    /// The class it names.
    pub class: ClassId,
    /// The text as written in the ontology.
    pub text: String,
    /// Its language tag, lower case (`""` when none).
    pub lang: String,
    /// Which property it came from.
    pub kind: LabelKind,
}

/// Case- and space-insensitive key: lower case, with white space, `_` and
/// `-` removed, so "Traffic lights", "traffic-lights" and the local name
/// "TrafficLights" are one key.
pub fn normalize(label: &str) -> String {
    if label.is_ascii() {
        // The same, byte by byte (most labels).
        // (`char::is_whitespace`, not `u8::is_ascii_whitespace`, which
        // leaves out the vertical tab.)
        let bytes = label.bytes().filter(|&b| !(b as char).is_whitespace() && b != b'_' && b != b'-');
        return bytes.map(|b| b.to_ascii_lowercase() as char).collect();
    }
    label.chars().filter(|c| !c.is_whitespace() && *c != '_' && *c != '-').flat_map(char::to_lowercase).collect()
}

/// Normalised label → every entry with that key: the keys sorted, each
/// key's entries a run of one flat list (no map node or list per key; a
/// lookup is a binary search).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LabelIndex {
    /// Distinct keys, sorted.
    keys: Vec<String>,
    /// `entries[starts[i]..starts[i + 1]]` are `keys[i]`'s, sorted.
    starts: Vec<usize>,
    entries: Vec<LabelEntry>,
}

impl LabelIndex {
    /// Index the given entries (duplicates are kept once).
    pub fn new(entries: impl IntoIterator<Item = LabelEntry>) -> Self {
        // Sorted by key, then by the entry order (which compares every
        // field, so equal entries end up adjacent), then cut into runs.
        let mut keyed: Vec<(String, LabelEntry)> =
            entries.into_iter().map(|e| (normalize(&e.text), e)).filter(|(key, _)| !key.is_empty()).collect();
        keyed.sort_unstable_by(|(ka, a), (kb, b)| {
            (ka, a.kind, a.class, &a.lang, &a.text).cmp(&(kb, b.kind, b.class, &b.lang, &b.text))
        });
        keyed.dedup();
        let mut index = LabelIndex { keys: Vec::new(), starts: Vec::new(), entries: Vec::with_capacity(keyed.len()) };
        for (key, e) in keyed {
            if index.keys.last() != Some(&key) {
                index.keys.push(key);
                index.starts.push(index.entries.len());
            }
            index.entries.push(e);
        }
        index.starts.push(index.entries.len());
        index
    }

    /// Every key with its entries, in key order.
    fn runs(&self) -> impl Iterator<Item = (&String, &[LabelEntry])> {
        self.keys.iter().enumerate().map(|(i, k)| (k, &self.entries[self.starts[i]..self.starts[i + 1]]))
    }

    /// The entries of a normalised key.
    fn entries_of(&self, key: &str) -> Option<&[LabelEntry]> {
        let i = self.keys.binary_search_by(|k| k.as_str().cmp(key)).ok()?;
        Some(&self.entries[self.starts[i]..self.starts[i + 1]])
    }

    /// Classes a label names, best first: entries in the preferred language
    /// (or with no language) first, then by label kind, then class id.
    pub fn lookup(&self, label: &str, preferred_lang: Option<&str>) -> Vec<ClassId> {
        self.lookup_ranked(label, preferred_lang).into_iter().map(|(_, c)| c).collect()
    }

    /// [`LabelIndex::lookup`] with each class's best rank (language rank:
    /// 0 the preferred language, 1 none, 2 another; then the label kind):
    /// the classes of the first rank are the ones the label names equally.
    pub fn lookup_ranked(&self, label: &str, preferred_lang: Option<&str>) -> Vec<((u8, LabelKind), ClassId)> {
        let Some(entries) = self.entries_of(&normalize(label)) else {
            return Vec::new();
        };
        let pref = preferred_lang.map(str::to_ascii_lowercase);
        let rank = |e: &LabelEntry| {
            let lang_rank = match &pref {
                Some(p) if e.lang == *p || e.lang.starts_with(&format!("{p}-")) => 0,
                _ if e.lang.is_empty() => 1,
                Some(_) => 2,
                None => 1,
            };
            ((lang_rank, e.kind), e.class)
        };
        let mut ranked: Vec<((u8, LabelKind), ClassId)> = entries.iter().map(rank).collect();
        ranked.sort();
        let mut out: Vec<((u8, LabelKind), ClassId)> = Vec::new();
        for r in ranked {
            if !out.iter().any(|(_, c)| *c == r.1) {
                out.push(r);
            }
        }
        out
    }

    /// Keys that name more than one class, with those classes. A local
    /// name's alternative ([`LabelKind::LocalNamePart`]) that another
    /// class has as a label is not ambiguous: the label ranks first.
    pub fn ambiguous(&self) -> Vec<(String, Vec<ClassId>)> {
        self.runs()
            .filter_map(|(k, v)| {
                let only_parts = v.iter().all(|e| e.kind == LabelKind::LocalNamePart);
                let mut classes: Vec<ClassId> =
                    v.iter().filter(|e| only_parts || e.kind != LabelKind::LocalNamePart).map(|e| e.class).collect();
                classes.sort_unstable();
                classes.dedup();
                (classes.len() > 1).then(|| (k.clone(), classes))
            })
            .collect()
    }

    /// Up to `n` labels closest to `label` (Jaro–Winkler on the normalised
    /// keys, at least 0.7), best first, shown as written in the ontology.
    pub fn suggest(&self, label: &str, n: usize) -> Vec<String> {
        let key = normalize(label);
        let mut scored: Vec<(f64, &str)> = self
            .runs()
            .map(|(k, v)| (strsim::jaro_winkler(&key, k), v[0].text.as_str()))
            .filter(|(s, _)| *s >= 0.7)
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(b.1)));
        let mut out: Vec<String> = Vec::new();
        for (_, t) in scored {
            if !out.iter().any(|o| o == t) {
                out.push(t.to_string());
            }
            if out.len() == n {
                break;
            }
        }
        out
    }

    /// Number of distinct keys.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether there are no labels.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(class: u32, text: &str, lang: &str, kind: LabelKind) -> LabelEntry {
        LabelEntry { class: ClassId(class), text: text.into(), lang: lang.into(), kind }
    }

    #[test]
    fn normalisation_ignores_case_space_and_dashes() {
        assert_eq!(normalize("  Traffic   Lights "), "trafficlights");
        assert_eq!(normalize("traffic-lights"), normalize("TrafficLights"));
        // The ASCII path is the general one on every ASCII character.
        let ascii: String = (0u8..128).map(char::from).collect();
        let general: String = ascii
            .chars()
            .filter(|c| !c.is_whitespace() && *c != '_' && *c != '-')
            .flat_map(char::to_lowercase)
            .collect();
        assert_eq!(normalize(&ascii), general);
        assert_eq!(normalize("Caffè\u{0B}Bar"), "caffèbar");
    }

    #[test]
    fn preferred_language_ranks_first() {
        let idx = LabelIndex::new([e(1, "Bar", "en", LabelKind::Label), e(2, "bar", "it", LabelKind::Label)]);
        assert_eq!(idx.lookup("BAR", Some("it")), vec![ClassId(2), ClassId(1)]);
        assert_eq!(idx.lookup("bar", Some("en")), vec![ClassId(1), ClassId(2)]);
        assert_eq!(idx.ambiguous().len(), 1);
        assert!(idx.lookup("pub", None).is_empty());
    }

    #[test]
    fn camel_and_snake_case_names_split_into_words_and_or_alternatives() {
        assert_eq!(words("CafeOrCoffeeShop"), ["Cafe", "Or", "Coffee", "Shop"]);
        assert_eq!(words("traffic_lights"), ["traffic", "lights"]);
        assert_eq!(words("HTTPServer2Go"), ["HTTP", "Server2", "Go"]);
        assert_eq!(or_alternatives("CafeOrCoffeeShop"), ["Cafe", "Coffee Shop"]);
        assert_eq!(or_alternatives("bar_or_pub"), ["bar", "pub"]);
        assert!(or_alternatives("Orchard").is_empty(), "\"Or\" inside a word is not a word");
        assert!(or_alternatives("OrOr").is_empty());
        // A part another class is labelled with ranks after that label, and
        // is no ambiguity.
        let idx = LabelIndex::new([
            e(1, "CafeOrCoffeeShop", "", LabelKind::LocalName),
            e(1, "Coffee Shop", "", LabelKind::LocalNamePart),
            e(1, "Cafe", "", LabelKind::LocalNamePart),
            e(2, "Cafe", "en", LabelKind::Label),
        ]);
        assert_eq!(idx.lookup("coffee shop", None), vec![ClassId(1)]);
        assert_eq!(idx.lookup("cafe", None), vec![ClassId(2), ClassId(1)]);
        assert!(idx.ambiguous().is_empty(), "{:?}", idx.ambiguous());
    }

    #[test]
    fn suggestions_are_close_labels() {
        let idx = LabelIndex::new([e(1, "Bakery", "en", LabelKind::Label), e(2, "Church", "en", LabelKind::Label)]);
        assert_eq!(idx.suggest("bakrey", 3), vec!["Bakery".to_string()]);
    }
}
